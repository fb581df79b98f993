// The two-lane contact filter: for every pair that is not NaN it passes exactly the pairs for
// which contact_time() returns a time, so that a prediction that skips the others finds the
// same contacts.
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

}  // namespace
}  // namespace fractal
