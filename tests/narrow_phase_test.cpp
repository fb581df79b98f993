// Narrow phase against brute force: for random pairs of clusters (some larger than the box,
// many images, long windows) the branch and bound finds the same first contact as trying
// every particle pair in every image.
#include "fractal/narrow_phase.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <set>

namespace fractal {
namespace {

struct TwoClusters {
  ClusterForest forest;
  std::uint32_t root_a = 0, root_b = 0;
  std::vector<std::uint32_t> a, b;
  explicit TwoClusters(std::size_t n) : forest(n) {}
};

// Particles of cluster A are 0..na-1, of B na..na+nb-1, at random body offsets (a random
// walk of unit steps, so clusters are string-like and extend over several diameters).
TwoClusters make(std::mt19937_64& rng, std::size_t na, std::size_t nb) {
  TwoClusters t(na + nb);
  std::uniform_real_distribution<double> angle(0, 6.283185307179586);
  for (int side = 0; side < 2; ++side) {
    const std::size_t first = side == 0 ? 0 : na, count = side == 0 ? na : nb;
    Vec2 p = Vec2::Zero();
    std::uint32_t root = static_cast<std::uint32_t>(first);
    for (std::size_t k = 0; k < count; ++k) {
      const double phi = angle(rng);
      if (k > 0) p += Vec2(std::cos(phi), std::sin(phi)) * 1.01;
      const auto id = static_cast<std::uint32_t>(first + k);
      t.forest.set_offset(id, p);
      (side == 0 ? t.a : t.b).push_back(id);
      if (k > 0) root = t.forest.merge(root, id, Vec2::Zero());
    }
    (side == 0 ? t.root_a : t.root_b) = root;
  }
  return t;
}

Contact brute_force(const TwoClusters& t, const Vec2& offset, const Vec2& u, double horizon, double box) {
  Contact best;
  for (const std::uint32_t p : t.a) {
    for (const std::uint32_t q : t.b) {
      for (int kx = -6; kx <= 6; ++kx) {
        for (int ky = -6; ky <= 6; ++ky) {
          const Vec2 r = offset + Vec2(kx * box, ky * box) + t.forest.offset(q) - t.forest.offset(p);
          const double time = contact_time(r, u);
          if (time > horizon) continue;
          if (time < best.time || (time == best.time && (p < best.particle_a || (p == best.particle_a && q < best.particle_b)))) {
            best = {time, p, q};
          }
        }
      }
    }
  }
  return best;
}

TEST(NarrowPhase, AgreesWithBruteForceOverManyPairsAndImages) {
  std::mt19937_64 rng(2024);
  std::uniform_real_distribution<double> unit(0, 1);
  int found = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const std::size_t na = 1 + rng() % 40, nb = 1 + rng() % 40;
    const TwoClusters t = make(rng, na, nb);
    const double box = 10.0 + 20.0 * unit(rng);
    const Vec2 offset(box * (unit(rng) - 0.5), box * (unit(rng) - 0.5));
    const Vec2 u(unit(rng) - 0.5, unit(rng) - 0.5);
    const double horizon = 40.0 * unit(rng);
    NarrowPhaseScratch scratch;
    const Contact fast = first_contact(t.forest, t.root_a, t.root_b, offset, u, horizon, box, scratch);
    const Contact slow = brute_force(t, offset, u, horizon, box);
    ASSERT_EQ(fast.found(), slow.found()) << "trial " << trial;
    if (!slow.found()) continue;
    ++found;
    EXPECT_EQ(fast.particle_a, slow.particle_a) << "trial " << trial;
    EXPECT_EQ(fast.particle_b, slow.particle_b) << "trial " << trial;
    EXPECT_DOUBLE_EQ(fast.time, slow.time) << "trial " << trial;
  }
  EXPECT_GT(found, 100);  // the trials exercise contacts, not only misses
}

TEST(NarrowPhase, EqualVelocitiesNeverTouch) {
  std::mt19937_64 rng(1);
  const TwoClusters t = make(rng, 10, 10);
  NarrowPhaseScratch scratch;
  EXPECT_FALSE(first_contact(t.forest, t.root_a, t.root_b, {3, 0}, {0, 0}, 1e9, 50.0, scratch).found());
}

TEST(NarrowPhase, ContactAcrossTheBoundaryUsesTheNearImage) {
  ClusterForest forest(2);
  NarrowPhaseScratch scratch;
  // B sits 19 to the right of A in a box of 20: its near image is 1 to the left, touching
  // now; moving left it recedes from that image and meets the far one when 19 - t = 1.
  const Contact c = first_contact(forest, 0, 1, {19.0, 0.0}, {-1.0, 0.0}, 100.0, 20.0, scratch);
  ASSERT_TRUE(c.found());
  EXPECT_NEAR(c.time, 18.0, 1e-12);
  const Contact d = first_contact(forest, 0, 1, {19.0, 0.0}, {1.0, 0.0}, 100.0, 20.0, scratch);
  ASSERT_TRUE(d.found());
  EXPECT_EQ(d.time, 0.0);  // touching the image at distance 1 and approaching it
}

// A path that reaches no countable set of images (an infinite horizon with a nonzero
// relative velocity, as a speed whose square underflowed once made) is an error, not a loop
// over 2^63 images; a long one that stays countable is still searched.
TEST(NarrowPhase, AnEndlessRelativePathIsAnErrorNotAHang) {
  ClusterForest forest(2);
  NarrowPhaseScratch scratch;
  const double inf = std::numeric_limits<double>::infinity();
  EXPECT_THROW(first_contact(forest, 0, 1, {3.0, 0.0}, {1e-300, 0.0}, inf, 20.0, scratch), std::logic_error);
  EXPECT_THROW(first_contact(forest, 0, 1, {3.0, 0.0}, {1.0, 1.0}, 1e300, 20.0, scratch), std::logic_error);
  const Contact c = first_contact(forest, 0, 1, {3.0, 0.5}, {-1e-3, 0.0}, 1e5, 20.0, scratch);
  ASSERT_TRUE(c.found());
  EXPECT_NEAR(c.time, (3.0 - std::sqrt(0.75)) / 1e-3, 1e-6);
}

// near_pairs against every particle pair in every image: each pair within the gap in some
// image is listed, and none listed is farther than the gap (plus round-off) in all images.
// Clusters of up to 80 particles whose circles overlap deep down, so that the walk holds
// many more pairs than its lookahead queue.
TEST(NarrowPhase, NearPairsAreEveryPairWithinTheGap) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> unit(0, 1);
  std::size_t listed_in_all = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const std::size_t na = 1 + rng() % 80, nb = 1 + rng() % 80;
    const TwoClusters t = make(rng, na, nb);
    const double box = 12.0 + 20.0 * unit(rng);
    const Vec2 offset(6.0 * (unit(rng) - 0.5), 6.0 * (unit(rng) - 0.5));
    const double gap = 0.5 * unit(rng);
    std::vector<std::pair<std::uint32_t, std::uint32_t>> listed;
    std::vector<NarrowPhaseScratch::NodePair> stack;
    near_pairs(t.forest, t.root_a, t.root_b, offset, gap, box, listed, stack);
    const auto nearest = [&](std::uint32_t p, std::uint32_t q) {
      double d = 1e300;
      for (int kx = -6; kx <= 6; ++kx) {
        for (int ky = -6; ky <= 6; ++ky) {
          d = std::min(d, (offset + Vec2(kx * box, ky * box) + t.forest.offset(q) - t.forest.offset(p)).norm());
        }
      }
      return d;
    };
    std::set<std::pair<std::uint32_t, std::uint32_t>> expected, got(listed.begin(), listed.end());
    for (const std::uint32_t p : t.a) {
      for (const std::uint32_t q : t.b) {
        if (nearest(p, q) <= 1.0 + gap) expected.insert({p, q});
      }
    }
    for (const auto& pq : expected) EXPECT_TRUE(got.contains(pq)) << "trial " << trial << ": left out " << pq.first << ", " << pq.second;
    for (const auto& [p, q] : got) EXPECT_LE(nearest(p, q), 1.0 + gap + 1e-6) << "trial " << trial;
    listed_in_all += expected.size();
  }
  EXPECT_GT(listed_in_all, 2000u);  // the trials list many pairs, not only a few
}

}  // namespace
}  // namespace fractal
