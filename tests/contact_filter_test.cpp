// The two-lane contact filter and its four- and eight-lane forms (AVX and AVX-512, where the
// CPU has them): for every
// pair that is not NaN each passes exactly the pairs for which contact_time() returns a time,
// so that a prediction that skips the others finds the same contacts.
#include "fractal/contact_filter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "fractal/contact_time.hpp"

namespace fractal {
namespace {

struct Pair {
  Vec2 r, u;
};

// The filter's bits for two pairs, against contact_time() for each; the pair's index in the
// message of a failure.
void expect_same(const Pair& p, const Pair& q, std::size_t at) {
  const unsigned bits = may_contact(Lanes2{p.r.x(), q.r.x()}, Lanes2{p.r.y(), q.r.y()}, Lanes2{p.u.x(), q.u.x()},
                                    Lanes2{p.u.y(), q.u.y()});
  EXPECT_EQ((bits & 1u) != 0, contact_time(p.r, p.u) != kNever)
      << "pair " << at << ": r = (" << p.r.x() << ", " << p.r.y() << "), u = (" << p.u.x() << ", " << p.u.y() << ")";
  EXPECT_EQ((bits & 2u) != 0, contact_time(q.r, q.u) != kNever)
      << "pair " << at + 1 << ": r = (" << q.r.x() << ", " << q.r.y() << "), u = (" << q.u.x() << ", " << q.u.y() << ")";
}

#if defined(FRACTAL_FOUR_LANES)
// The four- or eight-lane filter's bits for four or eight pairs, against contact_time() for each.
template <std::size_t kLanes>
void expect_same_lanes(const Pair (&p)[kLanes], std::size_t at) {
  static_assert(kLanes == 4 || kLanes == 8);
  double rx[kLanes], ry[kLanes], ux[kLanes], uy[kLanes];
  for (std::size_t k = 0; k < kLanes; ++k) {
    rx[k] = p[k].r.x();
    ry[k] = p[k].r.y();
    ux[k] = p[k].u.x();
    uy[k] = p[k].u.y();
  }
  const unsigned bits = kLanes == 4 ? may_contact4(rx, ry, ux, uy) : may_contact8(rx, ry, ux, uy);
  EXPECT_EQ(bits >> kLanes, 0u);
  for (unsigned k = 0; k < kLanes; ++k) {
    EXPECT_EQ((bits >> k & 1u) != 0, contact_time(p[k].r, p[k].u) != kNever)
        << "pair " << at + k << ": r = (" << p[k].r.x() << ", " << p[k].r.y() << "), u = (" << p[k].u.x() << ", "
        << p[k].u.y() << ")";
  }
}

// Each of the cases in each of kLanes lanes, the other lanes holding other cases.
template <std::size_t kLanes>
void expect_each_case_in_each_lane(const std::vector<Pair>& cases) {
  for (std::size_t a = 0; a < cases.size(); ++a) {
    for (std::size_t lane = 0; lane < kLanes; ++lane) {
      Pair pairs[kLanes];
      for (std::size_t k = 0; k < kLanes; ++k) pairs[k] = cases[k == lane ? a : (a + k + 1) % cases.size()];
      expect_same_lanes(pairs, 0);
    }
  }
}
#endif

TEST(ContactFilter, EachCaseOfContactTimeInEitherLane) {
  const std::vector<Pair> cases = {
      {{3.0, 0.0}, {-1.0, 0.0}},           // head-on: a time
      {{3.0, 0.0}, {1.0, 0.0}},            // receding
      {{3.0, 0.0}, {0.0, 1.0}},            // sideways, b = 0: never
      {{10.0, 1.0 - 1e-12}, {-1.0, 0.0}},  // grazing, just hits
      {{10.0, 1.0 + 1e-12}, {-1.0, 0.0}},  // grazing, just misses
      {{10.0, 1.0}, {-1.0, 0.0}},          // tangent: discriminant 0, a time
      {{0.999999, 0.0}, {-1.0, 0.3}},      // overlapping and approaching: 0
      {{1.0, 0.0}, {1.0, 0.0}},            // touching and receding
      {{0.5, 0.0}, {-1.0, 5.0}},           // overlapping with a large miss distance: still 0
      {{3.0, 0.0}, {0.0, 0.0}},            // equal velocities
  };
  for (std::size_t a = 0; a < cases.size(); ++a) {
    for (std::size_t b = 0; b < cases.size(); ++b) expect_same(cases[a], cases[b], a);
  }
#if defined(FRACTAL_FOUR_LANES)
  // Each case in each of the four lanes, and of the eight, beside the others.
  if (!four_lanes_available()) return;
  expect_each_case_in_each_lane<4>(cases);
  if (!eight_lanes_available()) return;
  expect_each_case_in_each_lane<8>(cases);
#endif
}

TEST(ContactFilter, AgreesWithContactTimeOnRandomPairs) {
  // Positions within a few diameters (where the three tests all matter) and far out, speeds
  // of a thermal gas and extreme ones.
  std::mt19937_64 random(20261221);
  std::uniform_real_distribution<double> near(-3.0, 3.0), far(-40.0, 40.0), speed(-1.0, 1.0), fast(-1e3, 1e3);
  std::size_t passed = 0, total = 0;
  for (int k = 0; k < 200000; ++k) {
    const bool close = k % 2 == 0;
    const auto pick = [&] {
      Pair p;
      p.r = close ? Vec2(near(random), near(random)) : Vec2(far(random), far(random));
      p.u = k % 7 == 0 ? Vec2(fast(random), fast(random)) : Vec2(speed(random), speed(random));
      return p;
    };
    const Pair p = pick(), q = pick();
    expect_same(p, q, 2 * static_cast<std::size_t>(k));
    if (::testing::Test::HasFailure()) return;
    passed += (contact_time(p.r, p.u) != kNever) + (contact_time(q.r, q.u) != kNever);
    total += 2;
  }
  // Both outcomes were reached often.
  EXPECT_GT(passed, total / 20);
  EXPECT_LT(passed, total / 2);
}

#if defined(FRACTAL_FOUR_LANES)
// Random pairs, kLanes at a time, as in AgreesWithContactTimeOnRandomPairs.
template <std::size_t kLanes>
void expect_lanes_agree_on_random_pairs(std::uint64_t seed) {
  std::mt19937_64 random(seed);
  std::uniform_real_distribution<double> near(-3.0, 3.0), far(-40.0, 40.0), speed(-1.0, 1.0), fast(-1e3, 1e3);
  std::size_t passed = 0, total = 0;
  for (std::size_t k = 0; k < 400000 / kLanes; ++k) {
    Pair pairs[kLanes];
    for (std::size_t lane = 0; lane < kLanes; ++lane) {
      const bool close = (k + lane) % 2 == 0;
      pairs[lane].r = close ? Vec2(near(random), near(random)) : Vec2(far(random), far(random));
      pairs[lane].u = (k + lane) % 7 == 0 ? Vec2(fast(random), fast(random)) : Vec2(speed(random), speed(random));
      passed += contact_time(pairs[lane].r, pairs[lane].u) != kNever;
      ++total;
    }
    expect_same_lanes(pairs, kLanes * k);
    if (::testing::Test::HasFailure()) return;
  }
  EXPECT_GT(passed, total / 20);
  EXPECT_LT(passed, total / 2);
}

TEST(ContactFilter, FourLanesAgreeWithContactTimeOnRandomPairs) {
  if (!four_lanes_available()) GTEST_SKIP() << "this CPU does not run AVX";
  expect_lanes_agree_on_random_pairs<4>(20261224);
}

TEST(ContactFilter, EightLanesAgreeWithContactTimeOnRandomPairs) {
  if (!eight_lanes_available()) GTEST_SKIP() << "this CPU does not run AVX-512";
  expect_lanes_agree_on_random_pairs<8>(20261225);
}
#endif

}  // namespace
}  // namespace fractal
