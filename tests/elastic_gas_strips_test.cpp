// The elastic gas in strips (SimulationOptions::gas_strips) against the serial gas: any number
// of strips, on any number of threads, must give the serial run bit for bit (every collision,
// the state, the counters), also where the run stops inside a round (the collision target,
// max_events, a gas without collisions) and in scenes made to break a parallel gas.
#include <algorithm>
#include <gtest/gtest.h>
#include <tbb/global_control.h>
#include <tbb/task_arena.h>

#include <cstring>
#include <optional>
#include <string>

#include "fractal/elastic_gas.hpp"
#include "fractal/initial_state.hpp"
#include "campaign.hpp"

namespace fractal {
namespace {

ParticleState random_scene(std::size_t n, double nu, std::uint64_t seed) {
  ParticleState s = make_lattice(n, box_size_for(n, nu), Lattice::square);
  assign_random_velocities(s, seed);
  return s;
}

struct GasRun {
  StopReason stop = StopReason::done;
  ParticleState state;
  SimulationCounters counters;
  std::vector<MergeRecord> collisions;
  double time = 0.0;
  ElasticGas::StripRuns strips;
  std::uint64_t crossings_since_collision = 0;
};

GasRun run(const ParticleState& start, std::uint32_t strips, int threads, std::uint32_t target,
        std::uint64_t max_events = UINT64_MAX, std::uint64_t validate_every = 0) {
  GasRun r;
  tbb::task_arena arena(threads);
  arena.execute([&] {
    SimulationOptions options;
    options.gas_strips = strips;
    options.log_merges = true;
    options.max_events = max_events;
    options.validate_every = validate_every;
    ElasticGas gas(start, options);
    EXPECT_TRUE(gas.uses_cell_list());
    r.stop = gas.thermalize(target);
    r.state = gas.state();
    r.counters = gas.counters();
    r.collisions = gas.collisions();
    r.time = gas.time();
    r.strips = gas.strip_runs();
    r.crossings_since_collision = gas.crossings_since_collision();
  });
  return r;
}

bool same_bits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

void expect_same_run(const GasRun& got, const GasRun& want) {
  EXPECT_EQ(got.stop, want.stop);
  EXPECT_TRUE(same_bits(got.time, want.time));
  EXPECT_EQ(got.counters.events, want.counters.events);
  EXPECT_EQ(got.counters.stale_events, want.counters.stale_events);
  EXPECT_EQ(got.counters.elastic_collisions, want.counters.elastic_collisions);
  EXPECT_EQ(got.counters.refreshes, want.counters.refreshes);
  EXPECT_EQ(got.counters.predictions, want.counters.predictions);
  EXPECT_EQ(got.counters.candidate_pairs, want.counters.candidate_pairs);
  EXPECT_EQ(got.counters.node_pairs, want.counters.node_pairs);  // contact times computed (undone ones taken back)
  EXPECT_EQ(got.crossings_since_collision, want.crossings_since_collision);  // what the stall check counts
  ASSERT_EQ(got.collisions.size(), want.collisions.size());
  for (std::size_t k = 0; k < want.collisions.size(); ++k) {
    ASSERT_TRUE(same_bits(got.collisions[k].time, want.collisions[k].time)) << "collision " << k;
    ASSERT_EQ(got.collisions[k].particle_i, want.collisions[k].particle_i) << "collision " << k;
    ASSERT_EQ(got.collisions[k].particle_j, want.collisions[k].particle_j) << "collision " << k;
  }
  ASSERT_EQ(got.state.size(), want.state.size());
  for (std::size_t p = 0; p < want.state.size(); ++p) {
    ASSERT_TRUE(same_bits(got.state.position[p].x(), want.state.position[p].x()) &&
                same_bits(got.state.position[p].y(), want.state.position[p].y()) &&
                same_bits(got.state.velocity[p].x(), want.state.velocity[p].x()) &&
                same_bits(got.state.velocity[p].y(), want.state.velocity[p].y()))
        << "particle " << p;
  }
}

// Dilute, moderate and crowded gases (cells of 1.5 and of 1 spacing), 2 to 4 strips on 1, 2
// and 4 threads: rounds run, some are undone, and the run is the serial one.
TEST(ElasticGasStrips, AnyStripsAndThreadsGiveTheSerialRun) {
  for (const auto& [n, nu] : {std::pair<std::size_t, double>{6000, 0.01}, {3000, 0.3}, {3136, 0.78}}) {
    SCOPED_TRACE("N " + std::to_string(n) + " nu " + std::to_string(nu));
    const ParticleState start = random_scene(n, nu, 5);
    const GasRun serial = run(start, 1, 1, 3);
    ASSERT_EQ(serial.stop, StopReason::done);
    EXPECT_EQ(serial.strips.rounds, 0u);
    for (const auto& [strips, threads] : {std::pair<std::uint32_t, int>{2, 1}, {2, 2}, {3, 2}, {4, 4}, {4, 1}}) {
      SCOPED_TRACE("strips " + std::to_string(strips) + " threads " + std::to_string(threads));
      const GasRun got = run(start, strips, threads, 3);
      EXPECT_EQ(got.strips.strips, strips);
      EXPECT_GT(got.strips.rounds, 100u);
      EXPECT_GT(got.strips.round_events, got.counters.events / 2);  // most events ran in rounds
      expect_same_run(got, serial);
    }
  }
}

// With lanes run one after another (one thread), a later lane that stops earlier makes the
// first undo its events past the cut: the undo path is taken, and still exact.
TEST(ElasticGasStrips, UndoneRoundsAreExact) {
  const ParticleState start = random_scene(6000, 0.01, 8);
  const GasRun serial = run(start, 1, 1, 2);
  const GasRun got = run(start, 4, 1, 2);
  EXPECT_GT(got.strips.undone_rounds, 0u);
  EXPECT_LE(got.strips.undone_rounds, got.strips.rounds);  // rounds, not strips undone
  EXPECT_GT(got.strips.undone_events, 0u);
  expect_same_run(got, serial);
}

// Stops inside a round: max_events at odd counts, as the serial loop stops.
TEST(ElasticGasStrips, MaxEventsStopsWhereTheSerialLoopStops) {
  const ParticleState start = random_scene(6000, 0.05, 2);
  for (const std::uint64_t max_events : {1ull, 777ull, 12345ull, 54321ull}) {
    SCOPED_TRACE("max_events " + std::to_string(max_events));
    const GasRun serial = run(start, 1, 1, 5, max_events);
    ASSERT_EQ(serial.stop, StopReason::max_events);
    expect_same_run(run(start, 2, 2, 5, max_events), serial);
    expect_same_run(run(start, 3, 1, 5, max_events), serial);
  }
}

// Rounds whose kept events cannot hold a stop are taken whole, not one by one in the serial
// order (take_kept_whole): the count the stall and motion checks keep, crossings since the
// last collision, must still be the serial one wherever a run stops. Stops every few hundred
// events, dilute and at nu = 0.2 (where stale events come after a round's last collision).
TEST(ElasticGasStrips, CrossingsSinceTheLastCollisionAreCountedAsSerially) {
  for (const double nu : {0.01, 0.2}) {
    const ParticleState start = random_scene(3000, nu, 4);
    const std::uint64_t whole_run = run(start, 1, 1, 5).counters.events;
    ASSERT_GT(whole_run, 6000u);
    for (std::uint64_t max_events = 5000; max_events < std::min<std::uint64_t>(35000, whole_run); max_events += 487) {
      SCOPED_TRACE("nu " + std::to_string(nu) + " max_events " + std::to_string(max_events));
      const GasRun serial = run(start, 1, 1, 5, max_events);
      ASSERT_EQ(serial.stop, StopReason::max_events);
      const GasRun got = run(start, 2, 2, 5, max_events);
      EXPECT_EQ(got.crossings_since_collision, serial.crossings_since_collision);
      EXPECT_EQ(got.counters.events, serial.counters.events);
    }
  }
}

// A checkpoint of a run in strips continues as the serial run (the state holds no strips).
TEST(ElasticGasStrips, SaveAndLoadAcrossStripCounts) {
  const ParticleState start = random_scene(6000, 0.02, 3);
  const GasRun serial = run(start, 1, 1, 3);
  std::string saved;
  {
    SimulationOptions options;
    options.gas_strips = 3;
    options.log_merges = true;
    options.max_events = 40000;
    ElasticGas gas(start, options);
    ASSERT_EQ(gas.thermalize(3), StopReason::max_events);
    saved = gas.save();
  }
  SimulationOptions options;
  options.gas_strips = 2;
  auto gas = ElasticGas::load(saved, options);
  ASSERT_EQ(gas->thermalize(3), StopReason::done);
  GasRun got;
  got.stop = StopReason::done;
  got.state = gas->state();
  got.counters = gas->counters();
  got.collisions = gas->collisions();
  got.time = gas->time();
  expect_same_run(got, serial);
}

// No collisions at all: the serial loop's check at every 65536th crossing since the last
// contact ends the run at that crossing, in strips too.
TEST(ElasticGasStrips, AGasThatNeverCollidesStopsAtTheSameCrossing) {
  ParticleState s = make_lattice(2500, 400.0, Lattice::square);
  for (Vec2& v : s.velocity) v = Vec2(0.31, 0.17);
  const GasRun serial = run(s, 1, 1, 1);
  ASSERT_EQ(serial.stop, StopReason::no_more_events);
  ASSERT_EQ(serial.counters.elastic_collisions, 0u);
  expect_same_run(run(s, 2, 2, 1), serial);
  expect_same_run(run(s, 4, 1, 1), serial);
}

// The scene that broke the fifth session's strips: a lattice at rest, a band moving across it
// and one disk far faster than everything through a free lane, so that chains of events cross
// the strips' edges faster than any margin. The run is cut by max_events (before the disks
// at rest have all collided once: with margins of 0.97, after 29 653 events).
TEST(ElasticGasStrips, FastChainsAcrossStripEdgesStayExact) {
  ParticleState s;
  s.box_size = 200.0;
  const double spacing = 200.0 / 60.0;
  for (int row = 0; row < 60; ++row) {
    for (int column = 0; column < 60; ++column) {
      if (column == 30) continue;  // the free lane
      const Vec2 x((column + 0.5) * spacing, (row + 0.5) * spacing);
      s.position.push_back(x);
      s.velocity.push_back(x.y() >= 140.0 && x.y() < 160.0 ? Vec2(10.0, 0.0) : Vec2(0.0, 0.0));
    }
  }
  s.position.push_back(Vec2(30.5 * spacing, 10.0));
  s.velocity.push_back(Vec2(1.0, 700.0));
  const GasRun serial = run(s, 1, 1, 1, 25000);
  ASSERT_EQ(serial.stop, StopReason::max_events);
  ASSERT_GT(serial.counters.elastic_collisions, 1000u);
  for (const auto& [strips, threads] : {std::pair<std::uint32_t, int>{2, 1}, {2, 2}, {4, 2}, {6, 1}}) {
    SCOPED_TRACE("strips " + std::to_string(strips) + " threads " + std::to_string(threads));
    const GasRun got = run(s, strips, threads, 1, 25000);
    EXPECT_GT(got.strips.rounds, 0u);
    expect_same_run(got, serial);
  }
}


// The default (gas_strips 0) gives a strip to each thread only where each gets 64 rows of
// cells (fewer rows make rounds too short to pay, bench/RESULTS.md); asked for, strips go
// down to 8 rows. Cells are 1.5 mean spacings wide below nu = 0.15, one spacing above.
TEST(ElasticGasStrips, DefaultStripsNeedSixtyFourRowsEach) {
  // threads: the task arena's; limit: a global limit as `--threads` sets it (0: none).
  const auto strips = [](std::size_t n, double nu, std::uint32_t asked, int threads, std::size_t limit = 0) {
    std::uint32_t got = 0;
    std::optional<tbb::global_control> control;
    if (limit != 0) control.emplace(tbb::global_control::max_allowed_parallelism, limit);
    tbb::task_arena arena(threads);
    arena.execute([&] {
      SimulationOptions options;
      options.gas_strips = asked;
      const ElasticGas gas(random_scene(n, nu, 1), options);
      EXPECT_TRUE(gas.uses_cell_list());
      got = gas.strip_runs().strips;
    });
    return got;
  };
  EXPECT_EQ(strips(10000, 0.0078, 0, 2), 1u);   // 66 rows
  EXPECT_EQ(strips(10000, 0.0078, 2, 2), 2u);   // asked: 33 rows each
  EXPECT_EQ(strips(10000, 0.0078, 8, 2), 8u);   // asked: 8 rows each, more strips than threads
  EXPECT_EQ(strips(10000, 0.0078, 9, 2), 8u);   // never under 8 rows
  EXPECT_EQ(strips(40000, 0.0078, 0, 2), 2u);   // 133 rows
  EXPECT_EQ(strips(40000, 0.0078, 0, 8), 2u);   // 133 rows: two strips of 64, not eight
  EXPECT_EQ(strips(40000, 0.0078, 0, 1), 1u);   // one thread: serial
  EXPECT_EQ(strips(40000, 0.0078, 0, 2, 1), 1u);  // one thread by the global limit: serial
  EXPECT_EQ(strips(40000, 0.0078, 0, 2, 2), 2u);
  EXPECT_EQ(strips(10000, 0.78, 0, 2), 1u);     // 100 rows
  EXPECT_EQ(strips(19600, 0.78, 0, 4), 2u);     // 140 rows
}

// A campaign of random gases in strips (tests/campaign.hpp): 1500 to 30000 disks at packing
// fractions from 0.005 to 0.85 (or the nearest below that the lattice holds; square or
// hexagonal lattice), some with a band of disks running fast across the rest, run in 2 to 12
// strips as asked (fewer where the rows run short, never one) in a task arena of 1, 2, 4 or
// 8 threads, to a random collision target or cut by max_events, both validated every N/8 to
// 2N events: each must be the serial run bit for bit.
TEST(ElasticGasStrips, RandomCampaign) {
  testing_campaign::run_scenes(testing_campaign::campaign(), [](std::uint64_t seed) {
    testing_campaign::CampaignRng rng(seed, 0x57'121b'5ULL);
    const auto n = static_cast<std::size_t>(rng.log_uniform(1500.0, 30000.0));
    double nu = rng.log_uniform(0.005, 0.85);
    const Lattice lattice = nu >= kSquareLatticeLimit || rng.chance(0.3) ? Lattice::hexagonal : Lattice::square;
    ParticleState start = testing_campaign::fitting_lattice(n, nu, lattice);
    assign_random_velocities(start, rng.bits());
    const bool band = rng.chance(0.25);
    if (band) {  // a band of rows moving fast along x or y across the rest
      const double lo = rng.uniform(0.0, 0.9) * start.box_size, width = rng.uniform(0.02, 0.1) * start.box_size;
      const Vec2 push = rng.chance(0.5) ? Vec2(rng.log_uniform(3.0, 300.0), 0.0) : Vec2(0.0, rng.log_uniform(3.0, 300.0));
      for (std::size_t p = 0; p < n; ++p) {
        if (start.position[p].y() >= lo && start.position[p].y() < lo + width) start.velocity[p] += push;
      }
    }
    const auto strips = static_cast<std::uint32_t>(rng.between(2, 12));
    const int threads = 1 << rng.between(0, 3);
    const auto target = static_cast<std::uint32_t>(rng.between(1, 3));
    const std::uint64_t max_events = rng.chance(0.3) ? rng.between(1, 20 * n) : UINT64_MAX;
    const std::uint64_t validate_every = rng.between(n / 8 + 1, 2 * n);  // O(N) a validation
    SCOPED_TRACE("N " + std::to_string(n) + ", nu " + std::to_string(nu) + ", " +
                 to_string(lattice) + (band ? ", a fast band" : "") + ", strips " + std::to_string(strips) + ", threads " +
                 std::to_string(threads) + ", target " + std::to_string(target) +
                 (max_events != UINT64_MAX ? ", max_events " + std::to_string(max_events) : std::string()));
    const GasRun serial = run(start, 1, 1, target, max_events, validate_every);
    const GasRun got = run(start, strips, threads, target, max_events, validate_every);
    // Fewer strips than asked where the rows run short (8 rows a strip), never fewer than 2.
    EXPECT_GE(got.strips.strips, 2u) << "strips used";
    EXPECT_LE(got.strips.strips, strips) << "strips used";
    expect_same_run(got, serial);
  });
}

}  // namespace
}  // namespace fractal
