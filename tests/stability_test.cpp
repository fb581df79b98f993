// Where event-driven methods break: grazing and tangent contacts, contacts at exactly
// distance 1 after a merge, touching but receding pairs, equal velocities, huge times,
// clusters spanning the box, packings at the lattice limits, N = 1 and 2, and scenes in
// which nothing can ever touch again. Every case asserts the exact expected outcome, with
// validation mode on.
#include <gtest/gtest.h>

#include <cmath>

#include "fractal/contact_time.hpp"
#include "fractal/initial_state.hpp"
#include "fractal/simulation.hpp"
#include "reference/brute_force.hpp"

namespace fractal {
namespace {

ParticleState particles(double box, std::initializer_list<std::pair<Vec2, Vec2>> list) {
  ParticleState s;
  s.box_size = box;
  for (const auto& [p, v] : list) {
    s.position.push_back(p);
    s.velocity.push_back(v);
  }
  return s;
}

SimulationOptions checked(double max_time = std::numeric_limits<double>::infinity()) {
  SimulationOptions o;
  o.log_merges = true;
  o.validate_every = 1;
  o.max_time = max_time;
  return o;
}

TEST(Stability, GrazingContactJustInsideTouches) {
  const double b = 1.0 - 1e-12;
  Simulation sim(particles(50, {{{10, 10}, {0.5, 0}}, {{20, 10 + b}, {0, 0}}}), CollisionRule::sticking, checked());
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  // Expected from the offset the doubles really hold (10 + b rounds to a multiple of 2^-49).
  const long double dy = static_cast<long double>(10 + b) - 10.0L;
  const double expected = static_cast<double>((10.0L - std::sqrt((1.0L - dy) * (1.0L + dy))) / 0.5L);
  EXPECT_NEAR(sim.merges().at(0).time, expected, 1e-12 * expected);
}

TEST(Stability, GrazingContactJustOutsideNeverTouches) {
  // Along x the images repeat at the same y offset: this pair can never touch.
  Simulation sim(particles(50, {{{10, 10}, {0.5, 0}}, {{20, 11 + 1e-12}, {0, 0}}}), CollisionRule::sticking,
                 checked(1e4));
  EXPECT_EQ(sim.aggregate(), StopReason::max_time);
  EXPECT_EQ(sim.cluster_count(), 2u);
  EXPECT_EQ(sim.time(), 1e4);
}

TEST(Stability, TangentPathTouchesOnce) {
  Simulation sim(particles(50, {{{10, 10}, {0.5, 0}}, {{20, 11}, {0, 0}}}), CollisionRule::sticking, checked());
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_NEAR(sim.merges().at(0).time, 20.0, 1e-6);
}

TEST(Stability, TouchingButRecedingPairDoesNotMerge) {
  Simulation sim(particles(50, {{{10, 10}, {-0.1, 0}}, {{11, 10}, {0.1, 0}}}), CollisionRule::sticking, checked(100));
  EXPECT_EQ(sim.aggregate(), StopReason::max_time);
  EXPECT_EQ(sim.cluster_count(), 2u);
}

TEST(Stability, ContactAtExactlyDistanceOneAfterAMergeIsNotLost) {
  // Outer particles close in on the middle one at the same speed: both contacts are at
  // t = 1; after the first merge the second pair is at distance exactly 1 and approaching.
  Simulation sim(particles(50, {{{8, 10}, {0.5, 0}}, {{10, 10}, {0, 0}}, {{12, 10}, {-0.5, 0}}}),
                 CollisionRule::sticking, checked());
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  ASSERT_EQ(sim.merges().size(), 2u);
  EXPECT_EQ(sim.merges()[0].time, 2.0);
  EXPECT_EQ(sim.merges()[1].time, 2.0);
  EXPECT_EQ(sim.merges()[0].particle_i, 0u);  // the total order: lower cluster ids first
  EXPECT_EQ(sim.merges()[1].cluster_size, 3u);
  EXPECT_NEAR(sim.momentum().norm(), 0.0, 1e-15);
}

TEST(Stability, MergedPairAtContactDoesNotTouchAgainWhileReceding) {
  // A hits B, the merged pair moves on; a third particle follows behind, slower: never meets.
  Simulation sim(particles(100, {{{10, 10}, {1, 0}}, {{12, 10}, {0, 0}}, {{5, 10}, {0.2, 0}}}), CollisionRule::sticking,
                 checked(150));
  EXPECT_EQ(sim.aggregate(), StopReason::max_time);
  EXPECT_EQ(sim.merges().size(), 1u);
}

TEST(Stability, EqualVelocitiesEndTheRunWithAClearReason) {
  Simulation sim(particles(30, {{{5, 5}, {0.3, 0.2}}, {{15, 5}, {0.3, 0.2}}, {{5, 15}, {0.3, 0.2}}}),
                 CollisionRule::sticking, checked());
  EXPECT_EQ(sim.aggregate(), StopReason::no_more_events);
  EXPECT_EQ(sim.cluster_count(), 3u);
}

TEST(Stability, ParallelMissAlongALatticeDirectionStalls) {
  // Relative motion along x with a y gap of 2: periodic images repeat the miss forever.
  SimulationOptions o = checked();
  o.validate_every = 100000;
  Simulation sim(particles(30, {{{5, 5}, {0.3, 0}}, {{15, 7}, {-0.3, 0}}}), CollisionRule::sticking, o);
  EXPECT_EQ(sim.aggregate(), StopReason::stalled);
  EXPECT_EQ(sim.cluster_count(), 2u);
}

TEST(Stability, HugeTimesAndLongFlights) {
  // Gap of 5e5 closed at relative speed 1e-6: contact at t = (5e5 - 1) / 1e-6 ~ 5e11.
  Simulation sim(particles(1e6, {{{0, 0}, {5e-7, 0}}, {{5e5, 0}, {-5e-7, 0}}}), CollisionRule::sticking, checked());
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_NEAR(sim.merges().at(0).time, (5e5 - 1) / 1e-6, 1e-9 * 5e11);
  // Across many box lengths: in a box of 20 the pair meets after ~1e12 / ... flights.
  const double slope = 1.0 / 7.0;  // rational direction: the path closes after 7 laps
  Simulation laps(particles(20, {{{1, 1}, {1e-6, 1e-6 * slope}}, {{11, 4.5}, {0, 0}}}), CollisionRule::sticking,
                  checked());
  ASSERT_EQ(laps.aggregate(), StopReason::done);
  const auto reference = reference::brute_force_aggregation(particles(20, {{{1, 1}, {1e-6, 1e-6 * slope}}, {{11, 4.5}, {0, 0}}}));
  ASSERT_EQ(reference.size(), 1u);
  EXPECT_NEAR(laps.merges()[0].time, reference[0].time, 1e-9 * reference[0].time);
  EXPECT_GT(laps.merges()[0].time, 1e6);
}

TEST(Stability, SquareLatticeAtItsLimitTouchesEverywhereAtTheStart) {
  // N = 400 at nu = pi/4 exactly: spacing 1, every neighbour pair touching at t = 0.
  ParticleState s = make_lattice(400, box_size_for(400, kSquareLatticeLimit), Lattice::square);
  assign_random_velocities(s, 2);
  SimulationOptions o = checked();
  o.validate_every = 50;
  Simulation sim(s, CollisionRule::sticking, o);
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_EQ(sim.cluster_count(), 1u);
  EXPECT_EQ(sim.merges().front().time, 0.0);
}

TEST(Stability, HexagonalLatticeNearItsLimitAndPercolatingClusters) {
  // 26 x 30 sites: rows over columns close to 2 / sqrt 3, so the lattice is nearly regular.
  ParticleState s = make_lattice(780, box_size_for(780, 0.89), Lattice::hexagonal);
  assign_random_velocities(s, 4);
  SimulationOptions o = checked();
  o.validate_every = 50;
  Simulation sim(s, CollisionRule::sticking, o);
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_EQ(sim.cluster_count(), 1u);
}

TEST(Stability, SpanningClustersMatchTheReference) {
  ParticleState s = make_lattice(150, box_size_for(150, 0.6), Lattice::square);
  assign_random_velocities(s, 9);
  Simulation sim(s, CollisionRule::sticking, checked());
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  const auto reference = reference::brute_force_aggregation(s);
  ASSERT_EQ(reference.size(), sim.merges().size());
  for (std::size_t i = 0; i < reference.size(); ++i) {
    EXPECT_EQ(reference[i].particle_i, sim.merges()[i].particle_i) << i;
    EXPECT_EQ(reference[i].particle_j, sim.merges()[i].particle_j) << i;
    EXPECT_NEAR(reference[i].time, sim.merges()[i].time, 1e-9 * std::max(1.0, reference[i].time)) << i;
  }
}

TEST(Stability, OneAndTwoParticles) {
  Simulation one(particles(5, {{{1, 1}, {0.1, 0}}}), CollisionRule::sticking, checked());
  EXPECT_EQ(one.aggregate(), StopReason::done);
  Simulation gas(particles(5, {{{1, 1}, {0.1, 0}}}), CollisionRule::elastic, checked());
  EXPECT_EQ(gas.thermalize(10), StopReason::no_more_events);  // a lone particle never collides
  Simulation two(particles(5, {{{1, 1}, {0.1, 0.03}}, {{3, 3}, {-0.1, 0}}}), CollisionRule::sticking, checked());
  EXPECT_EQ(two.aggregate(), StopReason::done);
  EXPECT_EQ(two.merges().size(), 1u);
}

}  // namespace
}  // namespace fractal
