// Whole runs of the event loop: the merge rule, invariants checked by validation mode along
// the way (no overlap, momentum, energy, bookkeeping), a connected final cluster,
// thermalization statistics and reproducibility.
#include "fractal/simulation.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <numeric>
#include <string>

#include "fractal/initial_state.hpp"
#include "first_prediction.hpp"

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

// Near lists replace the tree searches of nearly resting pairs of large clusters: with them
// (here for every pair of clusters of 8 particles or more, so that a small dense scene uses
// many; in validation mode, which checks the lists and every use of one against the tree
// search) the merges, their times and the final state are those of the run without them,
// bit for bit, on one thread and on two, with the default skin and with a thin one (used up
// by the clusters' drift within a few windows).
TEST(Aggregation, NearListsChangeOnlyTheWork) {
  for (const double nu : {0.45, 0.7}) {
    SCOPED_TRACE("nu " + std::to_string(nu));
    const ParticleState start = random_scene(1500, nu, 3);
    SimulationOptions without;
    without.log_merges = true;
    without.near_list_size = 0;
    Simulation plain(start, CollisionRule::sticking, without);
    ASSERT_EQ(plain.aggregate(), StopReason::done);
    EXPECT_EQ(plain.counters().near_lists_built, 0u);
    for (const auto& [threads, skin] : {std::pair{1, 0.5}, std::pair{2, 0.5}, std::pair{1, 0.1}}) {
      SCOPED_TRACE("threads " + std::to_string(threads) + " skin " + std::to_string(skin));
      const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
      SimulationOptions with = without;
      with.near_list_size = 8;
      with.near_list_skin = skin;
      with.validate_every = 97;
      Simulation listed(start, CollisionRule::sticking, with);
      ASSERT_EQ(listed.aggregate(), StopReason::done);
      EXPECT_GT(listed.counters().near_lists_built, 10u);
      EXPECT_GT(listed.counters().near_list_pairs, 0u);
      ASSERT_EQ(listed.merges().size(), plain.merges().size());
      for (std::size_t k = 0; k < plain.merges().size(); ++k) {
        const MergeRecord &x = listed.merges()[k], &y = plain.merges()[k];
        ASSERT_TRUE(x.time == y.time && x.particle_i == y.particle_i && x.particle_j == y.particle_j &&
                    x.cluster_size == y.cluster_size)
            << "merge " << k;
      }
      EXPECT_EQ(listed.state_hash(), plain.state_hash());
    }
  }
}

// Freeing the queue and the grid at the end keeps the state and its hash, and stops the run.
TEST(Simulation, ReleasePredictionsKeepsTheStateAndEndsTheRun) {
  Simulation sim(random_scene(300, 0.1, 5), CollisionRule::sticking);
  sim.aggregate();
  const std::string hash = sim.state_hash();
  const ParticleState before = sim.state();
  const std::vector<std::uint32_t> clusters = sim.cluster_ids();
  sim.release_predictions();
  EXPECT_EQ(sim.state_hash(), hash);
  EXPECT_EQ(sim.state().position, before.position);
  EXPECT_EQ(sim.state().velocity, before.velocity);
  EXPECT_EQ(sim.cluster_ids(), clusters);
  EXPECT_THROW(sim.aggregate(), std::logic_error);
  EXPECT_THROW(sim.save(), std::logic_error);
  EXPECT_THROW(sim.validate(), std::logic_error);
}

// Sum of S^2 over the clusters of a state, divided by N: the weight-average size.
double weight_average(const std::vector<std::uint32_t>& cluster_of) {
  std::vector<std::uint64_t> size(cluster_of.size(), 0);
  for (const std::uint32_t c : cluster_of) ++size[c];
  std::uint64_t squares = 0;
  for (const std::uint64_t s : size) squares += s * s;
  return static_cast<double>(squares) / static_cast<double>(cluster_of.size());
}

TEST(TimeSeries, WeightAverageIsAtLeastTheNumberAverageAndEndsAtN) {
  SimulationOptions options;
  options.validate_every = 100;  // validate() also checks the running sum of S^2
  Simulation sim(random_scene(600, 0.05, 4), CollisionRule::sticking, options);
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  const auto& series = sim.time_series();
  ASSERT_GE(series.size(), 3u);
  EXPECT_EQ(series.front().weight_average_cluster_size, 1.0);
  EXPECT_EQ(series.back().weight_average_cluster_size, 600.0);
  EXPECT_EQ(series.back().mean_cluster_size, 600.0);
  bool strictly_above = false;
  for (std::size_t k = 0; k < series.size(); ++k) {
    EXPECT_GE(series[k].weight_average_cluster_size, series[k].mean_cluster_size) << "sample " << k;
    strictly_above = strictly_above || series[k].weight_average_cluster_size > series[k].mean_cluster_size;
    if (k > 0) {
      EXPECT_GE(series[k].weight_average_cluster_size, series[k - 1].weight_average_cluster_size);
    }
  }
  EXPECT_TRUE(strictly_above);  // unequal sizes along the way
}

// The kinetic energy a run subtracts merge by merge drifts by rounding, which the last samples
// (little energy left) showed as noise: -3.3e-16 a particle at the end of a run to one
// cluster, where the clusters' sum is about 1e-34. Those samples are the clusters' sum now.
TEST(TimeSeries, KineticEnergyOfTheLastSamplesIsTheClustersSum) {
  for (const std::uint64_t seed : {1, 2, 3, 4}) {
    Simulation sim(random_scene(3000, 0.1, seed), CollisionRule::sticking);
    ASSERT_EQ(sim.aggregate(), StopReason::done);
    const auto& series = sim.time_series();
    const double exact = sim.kinetic_energy() / 3000.0;
    EXPECT_LT(exact, 1e-28) << "seed " << seed;  // the centre of mass is at rest
    EXPECT_NEAR(series.back().kinetic_energy_per_particle, exact, 1e-30) << "seed " << seed;
    for (const TimeSample& sample : series) EXPECT_GE(sample.kinetic_energy_per_particle, 0.0) << "seed " << seed;
  }
}

TEST(TimeSeries, WeightAverageIsThatOfTheClustersPresent) {
  const ParticleState start = random_scene(800, 0.02, 6);
  for (const double stop : {20.0, 200.0, 2000.0}) {
    SimulationOptions options;
    options.max_time = stop;
    Simulation sim(start, CollisionRule::sticking, options);
    sim.aggregate();
    EXPECT_EQ(sim.time_series().back().time, sim.time());
    EXPECT_EQ(sim.time_series().back().weight_average_cluster_size, weight_average(sim.cluster_ids())) << stop;
  }
}

std::size_t distinct(std::vector<std::uint32_t> ids) {
  std::sort(ids.begin(), ids.end());
  return static_cast<std::size_t>(std::unique(ids.begin(), ids.end()) - ids.begin());
}

// A snapshot is the state that a run from `start` stopped by max_time at the snapshot's time
// shows, bit for bit, with as many clusters as it says.
void expect_state_of_the_run_stopped_then(const ParticleState& start, const Snapshot& s, const std::string& what) {
  SimulationOptions stop;
  stop.max_time = s.time;
  Simulation stopped(start, CollisionRule::sticking, stop);
  stopped.aggregate();
  EXPECT_EQ(stopped.cluster_count(), s.clusters) << what;
  EXPECT_EQ(distinct(s.cluster_of), s.clusters) << what;
  EXPECT_EQ(stopped.cluster_ids(), s.cluster_of) << what;
  const ParticleState a = stopped.state();
  ASSERT_EQ(a.size(), s.state.size()) << what;
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.position[i], s.state.position[i]) << what << " particle " << i;
    ASSERT_EQ(a.velocity[i], s.state.velocity[i]) << what << " particle " << i;
  }
}

TEST(Snapshots, TakenRightAfterTheMergeThatBringsTheCountToEachValue) {
  const ParticleState start = random_scene(500, 0.1, 9);
  SimulationOptions options;
  options.log_merges = true;
  Simulation plain(start, CollisionRule::sticking, options);
  ASSERT_EQ(plain.aggregate(), StopReason::done);

  options.snapshot_clusters = {2, 600, 100, 100, 250, 500};  // any order, repeats, values >= N
  std::vector<Snapshot> taken;
  options.snapshot = [&](const Snapshot& s) { taken.push_back(s); };
  Simulation sim(start, CollisionRule::sticking, options);
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_EQ(sim.state_hash(), plain.state_hash());  // snapshots do not change the run
  EXPECT_EQ(sim.snapshots_left(), 0u);
  const std::uint32_t expected[] = {500, 250, 100, 2};
  ASSERT_EQ(taken.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) {
    const Snapshot& s = taken[k];
    const std::string what = "snapshot at " + std::to_string(expected[k]);
    EXPECT_EQ(s.trigger, Snapshot::Trigger::clusters) << what;
    EXPECT_EQ(s.requested_clusters, expected[k]) << what;
    EXPECT_EQ(s.clusters, expected[k]) << what;
    // At the time of the merge that left this many clusters (the start for N).
    EXPECT_EQ(s.time, k == 0 ? 0.0 : plain.merges()[500 - expected[k] - 1].time) << what;
    expect_state_of_the_run_stopped_then(start, s, what);
  }
}

TEST(Snapshots, AtTimesShowTheFreeFlightStateAtThatTime) {
  const ParticleState start = random_scene(400, 0.05, 2);
  Simulation plain(start, CollisionRule::sticking);
  plain.aggregate();
  SimulationOptions options;
  options.snapshot_times = {50.0, 0.0, 1e12, 7.25};
  std::vector<Snapshot> taken;
  options.snapshot = [&](const Snapshot& s) { taken.push_back(s); };
  Simulation sim(start, CollisionRule::sticking, options);
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  EXPECT_EQ(sim.state_hash(), plain.state_hash());
  ASSERT_EQ(taken.size(), 3u);  // 1e12 lies after the last merge
  EXPECT_EQ(sim.snapshots_left(), 1u);
  const double expected[] = {0.0, 7.25, 50.0};
  for (std::size_t k = 0; k < 3; ++k) {
    const Snapshot& s = taken[k];
    const std::string what = "snapshot at t = " + std::to_string(expected[k]);
    EXPECT_EQ(s.trigger, Snapshot::Trigger::time) << what;
    EXPECT_EQ(s.requested_time, expected[k]) << what;
    EXPECT_EQ(s.time, expected[k]) << what;
    expect_state_of_the_run_stopped_then(start, s, what);
  }
}

TEST(Snapshots, AtTheTimeOfTheLastMerge) {
  const ParticleState start = random_scene(50, 0.05, 2);
  SimulationOptions options;
  options.log_merges = true;
  Simulation plain(start, CollisionRule::sticking, options);
  plain.aggregate();
  options.snapshot_times = {plain.time()};
  std::vector<Snapshot> taken;
  options.snapshot = [&](const Snapshot& s) { taken.push_back(s); };
  Simulation sim(start, CollisionRule::sticking, options);
  sim.aggregate();
  ASSERT_EQ(taken.size(), 1u);
  EXPECT_EQ(taken[0].time, plain.merges().back().time);
  EXPECT_EQ(taken[0].clusters, 1u);
}

TEST(Snapshots, ALimitLeavesTheLaterOnesOut) {
  SimulationOptions options;
  options.max_time = 30.0;
  options.snapshot_clusters = {1};
  options.snapshot_times = {10.0, 40.0};
  std::vector<Snapshot> taken;
  options.snapshot = [&](const Snapshot& s) { taken.push_back(s); };
  Simulation sim(random_scene(400, 0.05, 2), CollisionRule::sticking, options);
  EXPECT_EQ(sim.aggregate(), StopReason::max_time);
  ASSERT_EQ(taken.size(), 1u);
  EXPECT_EQ(taken[0].time, 10.0);
  EXPECT_EQ(sim.snapshots_left(), 2u);
}

// The first prediction of every cluster (tens of seconds at N = 10^7) reports its progress
// between waves: both passes, in order, each up to every cluster, before any event; the
// reports change nothing in the run.
TEST(Simulation, FirstPredictionReportsItsProgress) {
  const ParticleState start = random_scene(140000, 0.0078, 3);
  std::vector<Progress> reports;
  SimulationOptions limit;
  limit.max_events = 20000;
  Simulation sim(start, CollisionRule::sticking, testing_first_prediction::recording(limit, reports));
  // 137 chunks of 1024 in waves of 64: three reports a pass.
  testing_first_prediction::expect_first_prediction(reports, "aggregate", 140000, 2, {65536, 131072, 140000});
  reports.clear();
  EXPECT_EQ(sim.aggregate(), StopReason::max_events);
  ASSERT_FALSE(reports.empty());
  for (const Progress& p : reports) EXPECT_EQ(p.passes, 0);  // the events' own reports
  Simulation quiet(start, CollisionRule::sticking, limit);
  EXPECT_EQ(quiet.aggregate(), StopReason::max_events);
  EXPECT_EQ(quiet.state_hash(), sim.state_hash());
}

// An interrupt stops the first prediction between two waves; the phase then stops before
// any event, and the state saved then continues, once loaded, as the uninterrupted run.
TEST(Simulation, AnInterruptedFirstPredictionIsMadeAgainBeforeTheFirstEvent) {
  const ParticleState start = random_scene(140000, 0.0078, 3);
  SimulationOptions limit;
  limit.max_events = 20000;
  Simulation straight(start, CollisionRule::sticking, limit);
  ASSERT_EQ(straight.aggregate(), StopReason::max_events);

  std::atomic<bool> stop{false};
  std::size_t reports = 0;
  const SimulationOptions options = testing_first_prediction::interrupted_at_first_report(limit, stop, reports);
  Simulation interrupted(start, CollisionRule::sticking, options);
  EXPECT_EQ(reports, 1u);  // the first wave of pass 1, then the interrupt
  EXPECT_EQ(interrupted.aggregate(), StopReason::interrupted);
  EXPECT_EQ(reports, 1u);  // not made again while the interrupt stands
  EXPECT_EQ(interrupted.counters().events, 0u);
  EXPECT_EQ(interrupted.counters().predictions, 0u);
  EXPECT_THROW(interrupted.validate(), std::logic_error);
  const std::string saved = interrupted.save();
  const auto resumed = Simulation::load(saved, limit);
  EXPECT_EQ(resumed->aggregate(), StopReason::max_events);
  EXPECT_EQ(resumed->state_hash(), straight.state_hash());
  EXPECT_EQ(resumed->counters().predictions, straight.counters().predictions);
  EXPECT_EQ(resumed->counters().merges, straight.counters().merges);
  EXPECT_EQ(resumed->time_series().size(), straight.time_series().size());
  // The same engine, the interrupt withdrawn: its next phase predicts first.
  stop = false;
  EXPECT_EQ(interrupted.aggregate(), StopReason::max_events);
  EXPECT_GT(reports, 6u);  // a whole first prediction's six, and the events' own
  EXPECT_EQ(interrupted.state_hash(), straight.state_hash());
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
