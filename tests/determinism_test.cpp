// Determinism: the same scene gives the same state hash, merge log and time series for any
// number of worker threads (the parallel predictor reduces in a fixed order), and across
// repeated runs with the same thread count.
#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <string>
#include <vector>

#include "fractal/initial_state.hpp"
#include "fractal/simulation.hpp"

namespace fractal {
namespace {

struct Outcome {
  std::string hash;
  std::vector<MergeRecord> merges;
  std::vector<TimeSample> series;
  std::uint64_t parallel_predictions = 0;
};

Outcome run(const ParticleState& start, int threads, std::uint32_t thermalize) {
  const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(threads));
  ParticleState initial = start;
  if (thermalize > 0) {
    SimulationOptions strips;  // as many strips as threads (the default keeps small boxes serial)
    strips.gas_strips = static_cast<std::uint32_t>(threads);
    Simulation gas(start, CollisionRule::elastic, strips);
    gas.thermalize(thermalize);
    initial = gas.state();
  }
  SimulationOptions options;
  options.log_merges = true;
  Simulation sim(initial, CollisionRule::sticking, options);
  sim.aggregate();
  return {sim.state_hash(), sim.merges(), sim.time_series(), sim.counters().parallel_predictions};
}

void expect_same(const Outcome& a, const Outcome& b, const std::string& what) {
  EXPECT_EQ(a.hash, b.hash) << what;
  ASSERT_EQ(a.merges.size(), b.merges.size()) << what;
  for (std::size_t i = 0; i < a.merges.size(); ++i) {
    ASSERT_EQ(a.merges[i].time, b.merges[i].time) << what << " merge " << i;
    ASSERT_EQ(a.merges[i].particle_i, b.merges[i].particle_i) << what << " merge " << i;
    ASSERT_EQ(a.merges[i].particle_j, b.merges[i].particle_j) << what << " merge " << i;
  }
  ASSERT_EQ(a.series.size(), b.series.size()) << what;
  for (std::size_t i = 0; i < a.series.size(); ++i) {
    EXPECT_EQ(a.series[i].kinetic_energy_per_particle, b.series[i].kinetic_energy_per_particle) << what;
    EXPECT_EQ(a.series[i].weight_average_cluster_size, b.series[i].weight_average_cluster_size) << what;
  }
}

ParticleState scene(std::size_t n, double nu, std::uint64_t seed) {
  ParticleState s = make_lattice(n, box_size_for(n, nu), nu > kSquareLatticeLimit ? Lattice::hexagonal : Lattice::square);
  assign_random_velocities(s, seed);
  return s;
}

struct Case {
  std::size_t particles;
  double packing_fraction;
  std::uint32_t thermalize;
};

void PrintTo(const Case& c, std::ostream* os) {
  *os << "N=" << c.particles << " nu=" << c.packing_fraction << " K=" << c.thermalize;
}

class Determinism : public ::testing::TestWithParam<Case> {};

TEST_P(Determinism, SameBytesForAnyThreadCount) {
  const Case c = GetParam();
  const ParticleState start = scene(c.particles, c.packing_fraction, 17);
  const Outcome reference = run(start, 1, c.thermalize);
  expect_same(reference, run(start, 1, c.thermalize), "repeat with 1 thread");
  std::uint64_t parallel = 0;
  for (const int threads : {2, 3, 4, 8}) {
    const Outcome other = run(start, threads, c.thermalize);
    expect_same(reference, other, std::to_string(threads) + " threads");
    parallel += other.parallel_predictions;
  }
  EXPECT_EQ(reference.parallel_predictions, 0u);  // one thread: no task pool
  if (c.packing_fraction >= 0.3) {
    EXPECT_GT(parallel, 0u) << "the parallel path was not exercised";
  }
}

INSTANTIATE_TEST_SUITE_P(Densities, Determinism,
                         ::testing::Values(Case{3000, 0.01, 10}, Case{3000, 0.1, 10}, Case{5000, 0.3, 5},
                                           Case{5000, 0.6, 5}, Case{20000, 0.6, 0}, Case{100000, 0.0078, 0}),
                         [](const auto& info) {
                           std::string name = "N";
                           name += std::to_string(info.param.particles);
                           name += "_nu";
                           name += std::to_string(static_cast<int>(info.param.packing_fraction * 10000));
                           return name;
                         });

// A square lattice whose rows move in alternating directions: whole rows of contacts happen
// at exactly the same time, so the order comes from the total order alone.
TEST(Determinism, ExactlySimultaneousEvents) {
  const std::size_t side = 40;
  ParticleState s = make_lattice(side * side, box_size_for(side * side, 0.2), Lattice::square);
  for (std::size_t i = 0; i < s.size(); ++i) {
    const double v = ((i / side) % 2 == 0) ? 0.25 : -0.25;
    s.velocity[i] = Vec2(v, (i % side) % 2 == 0 ? 0.125 : -0.125);
  }
  const Outcome reference = run(s, 1, 0);
  ASSERT_FALSE(reference.merges.empty());
  std::size_t simultaneous = 0;
  for (std::size_t i = 1; i < reference.merges.size(); ++i) {
    simultaneous += reference.merges[i].time == reference.merges[i - 1].time ? 1 : 0;
  }
  EXPECT_GT(simultaneous, 10u) << "the scene should have exactly simultaneous merges";
  for (const int threads : {2, 4, 8}) expect_same(reference, run(s, threads, 0), std::to_string(threads) + " threads");
}

}  // namespace
}  // namespace fractal
