// Whole runs of the event loop: the merge rule, invariants checked by validation mode along
// the way (no overlap, momentum, energy, bookkeeping), a connected final cluster,
// thermalization statistics and reproducibility.
#include "fractal/simulation.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <numeric>

#include "fractal/initial_state.hpp"

namespace fractal {
namespace {

ParticleState two_particles(Vec2 p0, Vec2 v0, Vec2 p1, Vec2 v1, double box) {
  ParticleState s;
  s.box_size = box;
  s.position = {p0, p1};
  s.velocity = {v0, v1};
  return s;
}

ParticleState random_scene(std::size_t n, double nu, std::uint64_t seed, Lattice lattice = Lattice::square) {
  ParticleState s = make_lattice(n, box_size_for(n, nu), lattice);
  assign_random_velocities(s, seed);
  return s;
}

// Union-find over particles closer than 1 + tol: the final cluster must be one component.
bool contact_graph_connected(const ParticleState& s, double tolerance) {
  const std::size_t n = s.size();
  std::vector<std::size_t> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](std::size_t i) {
    while (parent[i] != i) i = parent[i] = parent[parent[i]];
    return i;
  };
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = i + 1; j < n; ++j) {
      if (minimum_image(Vec2(s.position[j] - s.position[i]), s.box_size).norm() <= 1.0 + tolerance) {
        parent[find(i)] = find(j);
      }
    }
  }
  for (std::size_t i = 1; i < n; ++i) {
    if (find(i) != find(0)) return false;
  }
  return true;
}

TEST(Merge, ConservesMomentumAndKeepsTheTouchingPairAtContact) {
  SimulationOptions options;
  options.log_merges = true;
  Simulation sim(two_particles({2, 5}, {0.5, 0.1}, {6, 5}, {-0.25, 0.1}, 20.0), CollisionRule::sticking, options);
  EXPECT_EQ(sim.aggregate(), StopReason::done);
  ASSERT_EQ(sim.merges().size(), 1u);
  EXPECT_NEAR(sim.merges()[0].time, 3.0 / 0.75, 1e-12);
  const ParticleState s = sim.state();
  EXPECT_NEAR(s.velocity[0].x(), 0.125, 1e-15);
  EXPECT_NEAR(s.velocity[1].y(), 0.1, 1e-15);
  EXPECT_NEAR(minimum_image(Vec2(s.position[1] - s.position[0]), 20.0).norm(), 1.0, 1e-12);
  EXPECT_EQ(sim.cluster_ids()[0], sim.cluster_ids()[1]);
}

TEST(Merge, AcrossThePeriodicBoundary) {
  SimulationOptions options;
  options.log_merges = true;
  Simulation sim(two_particles({0.5, 3}, {-0.5, 0}, {9.0, 3}, {0.5, 0}, 10.0), CollisionRule::sticking, options);
  EXPECT_EQ(sim.aggregate(), StopReason::done);
  ASSERT_EQ(sim.merges().size(), 1u);
  EXPECT_NEAR(sim.merges()[0].time, 0.5, 1e-12);  // gap 1.5 - 1 closed at speed 1
}

TEST(Aggregation, SameVelocityClustersNeverMeetAndTheRunEnds) {
  Simulation sim(two_particles({2, 5}, {0.3, 0.1}, {6, 5}, {0.3, 0.1}, 20.0), CollisionRule::sticking);
  const StopReason r = sim.aggregate();
  EXPECT_NE(r, StopReason::done);
  EXPECT_EQ(sim.cluster_count(), 2u);
}

TEST(Aggregation, InvariantsHoldThroughWholeRunsAcrossDensities) {
  for (const double nu : {0.01, 0.05, 0.2, 0.5, 0.78}) {
    SimulationOptions options;
    options.validate_every = 50;  // validation mode: overlap, momentum, energy, bookkeeping
    const ParticleState start = random_scene(400, nu, 7);
    Simulation sim(start, CollisionRule::sticking, options);
    ASSERT_EQ(sim.aggregate(), StopReason::done) << "nu=" << nu;
    EXPECT_EQ(sim.cluster_count(), 1u);
    EXPECT_EQ(sim.counters().merges, 399u);
    Vec2 p0 = Vec2::Zero();
    double scale = 0.0;
    for (const Vec2& v : start.velocity) {
      p0 += v;
      scale += v.norm();
    }
    EXPECT_LE((sim.momentum() - p0).norm(), 1e-12 * scale) << "nu=" << nu;
    EXPECT_TRUE(contact_graph_connected(sim.state(), 1e-9)) << "nu=" << nu;
    const auto& series = sim.time_series();
    ASSERT_GE(series.size(), 2u);
    EXPECT_EQ(series.front().clusters, 400u);
    EXPECT_EQ(series.back().clusters, 1u);
    for (std::size_t k = 1; k < series.size(); ++k) {
      EXPECT_LE(series[k].kinetic_energy_per_particle, series[k - 1].kinetic_energy_per_particle * (1 + 1e-12));
      EXPECT_LE(series[k].clusters, series[k - 1].clusters);
      EXPECT_GT(series[k].time, series[k - 1].time);
    }
  }
}

TEST(Aggregation, HexagonalDenseStart) {
  SimulationOptions options;
  options.validate_every = 100;
  Simulation sim(random_scene(500, 0.85, 3, Lattice::hexagonal), CollisionRule::sticking, options);
  EXPECT_EQ(sim.aggregate(), StopReason::done);
}

TEST(Thermalization, EveryParticleCollidesAndSpeedsBecomeMaxwellian) {
  SimulationOptions options;
  options.validate_every = 5000;
  const ParticleState start = random_scene(2500, 0.05, 11);
  Simulation gas(start, CollisionRule::elastic, options);
  const double energy = gas.kinetic_energy();
  ASSERT_EQ(gas.thermalize(10), StopReason::done);
  EXPECT_GE(gas.counters().elastic_collisions, 2500u * 10 / 2);
  EXPECT_NEAR(gas.kinetic_energy(), energy, 1e-9 * energy);
  const ParticleState s = gas.state();
  double speed = 0.0, speed2 = 0.0;
  for (const Vec2& v : s.velocity) {
    speed += v.norm();
    speed2 += v.squaredNorm();
  }
  speed /= 2500.0;
  speed2 /= 2500.0;
  // 2D Maxwell: <v> = sqrt(pi <v^2> / 4), about 0.36 for this energy (DESIGN.md §1).
  EXPECT_NEAR(speed, std::sqrt(3.14159265358979 * speed2 / 4.0), 0.01);
  EXPECT_NEAR(speed, 0.36, 0.02);
}

TEST(Simulation, SameInputGivesTheSameHash) {
  const ParticleState start = random_scene(300, 0.1, 5);
  Simulation a(start, CollisionRule::sticking), b(start, CollisionRule::sticking);
  a.aggregate();
  b.aggregate();
  EXPECT_EQ(a.state_hash(), b.state_hash());
  Simulation c(random_scene(300, 0.1, 6), CollisionRule::sticking);
  c.aggregate();
  EXPECT_NE(a.state_hash(), c.state_hash());
}

TEST(Simulation, SingleParticleIsAlreadyOneCluster) {
  ParticleState s;
  s.box_size = 5;
  s.position = {Vec2(1, 1)};
  s.velocity = {Vec2(0.1, 0)};
  Simulation sim(s, CollisionRule::sticking);
  EXPECT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_EQ(sim.cluster_count(), 1u);
}

}  // namespace
}  // namespace fractal

namespace fractal {
namespace {

// Scale: N = 10^5 at the paper's most dilute packing fraction aggregates to one cluster
// (without thermalization, to keep the suite short; bench/scaling.py times full runs).
TEST(Aggregation, HundredThousandParticlesAtNuPoint0078ReachOneCluster) {
  ParticleState start = make_lattice(100000, box_size_for(100000, 0.0078), Lattice::square);
  assign_random_velocities(start, 1);
  Simulation sim(start, CollisionRule::sticking);
  EXPECT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_EQ(sim.cluster_count(), 1u);
  EXPECT_EQ(sim.counters().merges, 99999u);
}

}  // namespace
}  // namespace fractal
