// The elastic gas against an all-pairs search, its conservation laws, its checkpoints and
// its corner cases (tiny boxes, nothing ever colliding, exactly simultaneous collisions).
#include "fractal/elastic_gas.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <tuple>
#include <vector>

#include "fractal/archive.hpp"
#include "fractal/contact_filter.hpp"
#include "fractal/contact_time.hpp"
#include "fractal/initial_state.hpp"
#include "first_prediction.hpp"
#include "campaign.hpp"

namespace fractal {
namespace {

ParticleState random_scene(std::size_t n, double nu, std::uint64_t seed, Lattice lattice = Lattice::square) {
  ParticleState s = make_lattice(n, box_size_for(n, nu), lattice);
  assign_random_velocities(s, seed);
  return s;
}

// The first collision from `s` by brute force: all pairs, ties in the order (time, lower id,
// higher id); last[p] is p's last partner (a pair that has just collided and still touches is
// receding). Returns the time from s's time. First in the nine images around each pair's
// nearest one, then in every image the pair could reach by that time (in a small box the
// first contact may come after the disks have run several boxes: a gas of 8 disks at
// nu = 0.002 has one 50 boxes from the start), up to 60 boxes away.
struct NextCollision {
  double time = kNever;
  std::uint32_t i = 0, j = 0;
};

template <class Reach>
NextCollision all_pairs_within(const ParticleState& s, const std::vector<std::uint32_t>& last, Reach&& reach) {
  NextCollision best;
  for (std::uint32_t i = 0; i < s.size(); ++i) {
    for (std::uint32_t j = i + 1; j < s.size(); ++j) {
      const Vec2 r0 = minimum_image(Vec2(s.position[j] - s.position[i]), s.box_size);
      const Vec2 u = s.velocity[j] - s.velocity[i];
      const int k = reach(u);
      for (int sx = -k; sx <= k; ++sx) {
        for (int sy = -k; sy <= k; ++sy) {
          double t = contact_time(Vec2(r0 + s.box_size * Vec2(sx, sy)), u);
          if (t == 0.0 && last[i] == j && last[j] == i) t = kNever;
          if (t < best.time) best = {t, i, j};
        }
      }
    }
  }
  return best;
}

NextCollision all_pairs_next(const ParticleState& s, const std::vector<std::uint32_t>& last) {
  const NextCollision near = all_pairs_within(s, last, [](const Vec2&) { return 1; });
  // A pair's images whose contact could come by then: |r0 + L k| - 1 <= |u| t, |r0| <= L/2
  // along each axis.
  return all_pairs_within(s, last, [&](const Vec2& u) {
    const double boxes = (u.norm() * near.time + 1.0) / s.box_size + 0.5;
    return boxes < 60.0 ? std::max(1, static_cast<int>(std::ceil(boxes))) : 60;
  });
}

// Steps the gas one event at a time (save, load with max_events one higher) and checks every
// collision against the brute-force search from the state just before it: each step is
// exact, so chaos (which soon separates two differently rounded runs) plays no part.
// (At most `checked` collisions, when given.)
void expect_every_collision_is_the_first(const ParticleState& start, std::uint32_t collisions,
                                         std::size_t checked = SIZE_MAX) {
  SimulationOptions log;
  log.log_merges = true;
  std::string saved = ElasticGas(start, log).save();
  std::vector<std::uint32_t> last(start.size(), UINT32_MAX);
  for (std::uint64_t events = 1;; ++events) {
    SimulationOptions one_more;
    one_more.max_events = events;
    auto gas = ElasticGas::load(saved, one_more);
    ASSERT_TRUE(gas->uses_cell_list());
    const ParticleState before = gas->state();
    const double t0 = gas->time();
    const std::size_t logged = gas->collisions().size();
    const StopReason stop = gas->thermalize(collisions);
    if (gas->collisions().size() > logged) {
      ASSERT_EQ(gas->collisions().size(), logged + 1);
      const MergeRecord& got = gas->collisions().back();
      const NextCollision want = all_pairs_next(before, last);
      ASSERT_EQ(got.particle_i, want.i) << "collision " << logged;
      ASSERT_EQ(got.particle_j, want.j) << "collision " << logged;
      ASSERT_NEAR(got.time, t0 + want.time, 1e-9 * (1.0 + got.time)) << "collision " << logged;
      last[got.particle_i] = got.particle_j;
      last[got.particle_j] = got.particle_i;
    }
    if (stop != StopReason::max_events) {
      ASSERT_EQ(stop, StopReason::done);
      return;
    }
    if (gas->collisions().size() >= checked) return;
    saved = gas->save();
  }
}

// A scene whose cells overflow: the gas checked after every event (the cells' copies of
// the paths included), and every collision checked against the all-pairs search.
void expect_valid_and_exact(const ParticleState& s, std::uint32_t validated = 3, std::uint32_t collisions = 2,
                            std::size_t checked = SIZE_MAX) {
  {
    SimulationOptions check;
    check.validate_every = 1;
    ElasticGas gas(s, check);
    ASSERT_TRUE(gas.uses_cell_list());
    EXPECT_EQ(gas.thermalize(validated), StopReason::done);
  }
  expect_every_collision_is_the_first(s, collisions, checked);
}

TEST(ElasticGas, EveryCollisionIsTheFirstOfAnAllPairsSearch) {
  for (const double nu : {0.01, 0.05, 0.2, 0.45, 0.75}) {
    for (std::uint64_t seed = 1; seed <= 3; ++seed) {
      SCOPED_TRACE("nu " + std::to_string(nu) + " seed " + std::to_string(seed));
      expect_every_collision_is_the_first(random_scene(100, nu, seed), 2);
    }
  }
}

// Few disks in a big box still get five cells a side (as wide as the box allows; cells of 1.5
// spacings would be fewer for N < 57, and are five up to N = 80): two disks
// listed in neighbouring cells may then lie more than half a box apart, each past its cell's
// far side, and their nearest image is not the cells' one (see contact() in elastic_gas.cpp).
// Such gases, checked after every event and against the all-pairs search (those of 70 disks,
// five cells of 1.5 spacings, for fewer collisions). (validate() once
// asked that no two neighbours touch before the next event in the nearest image, which these
// gases break: the next sweep's steps come first. And the gas of 8 disks at nu = 0.002 makes
// its 30th collision 50 boxes from where the disks were: a search in the nine images around
// the nearest one found none.)
TEST(ElasticGas, FewDisksInFiveCellsASideAreExact) {
  for (const std::size_t n : {8u, 12u, 20u, 30u, 70u}) {
    for (const double nu : {0.002, 0.01, 0.03}) {
      for (std::uint64_t seed = 1; seed <= 4; ++seed) {
        SCOPED_TRACE("N " + std::to_string(n) + ", nu " + std::to_string(nu) + ", seed " + std::to_string(seed));
        if (n < 57) {
          expect_valid_and_exact(random_scene(n, nu, seed), 15, 15);
        } else {
          expect_valid_and_exact(random_scene(n, nu, seed), 3, 2, 100);
        }
        if (HasFailure()) return;
      }
    }
  }
}

// A cell holds five paths in its block and lists the rest through the disks: a crowd of 30
// particles in one cell (side 15) makes most of them overflow, and every collision must
// still be the first of an all-pairs search, with the cells' copies of the paths valid.
TEST(ElasticGas, CrowdedCellsOverflowTheirSlotsExactly) {
  ParticleState s;
  s.box_size = 100.0;
  for (int k = 0; k < 100; ++k) {
    const Vec2 x = k < 30 ? Vec2(1.0 + 1.2 * (k % 6), 1.0 + 1.2 * (k / 6))
                          : Vec2(20.0 + 8.5 * ((k - 30) % 9), 20.0 + 8.5 * ((k - 30) / 9));
    s.position.push_back(x);
    s.velocity.push_back(Vec2::Zero());
  }
  assign_random_velocities(s, 7);
  expect_valid_and_exact(s);
}

// Gases from nu = 0.15 on keep two paths in a cell of one spacing: four disks in the corners
// of one cell (side 12/9) of an otherwise square lattice at nu = 0.52 make two of them
// overflow, and every collision must still be the first of an all-pairs search.
TEST(ElasticGas, CrowdedDenseCellsOverflowTheirTwoSlotsExactly) {
  ParticleState s;
  s.box_size = 12.0;
  for (int i = 0; i < 10; ++i) {
    for (int j = 0; j < 10; ++j) {
      const bool next_to_crowd = (i <= 1 || i == 9) && (j <= 1 || j == 9);
      if (!next_to_crowd) s.position.push_back(Vec2(0.6 + 1.2 * i, 0.6 + 1.2 * j));
    }
  }
  for (const Vec2& corner : {Vec2(0.05, 0.05), Vec2(1.2, 0.05), Vec2(0.05, 1.2), Vec2(1.2, 1.2)}) {
    s.position.push_back(corner);
  }
  s.velocity.assign(s.position.size(), Vec2::Zero());
  ASSERT_GE(static_cast<double>(s.size()) * 3.14159265358979 / 4.0, 0.5 * s.box_size * s.box_size);  // dense
  for (std::size_t p = 0; p < s.size(); ++p) {
    for (std::size_t q = p + 1; q < s.size(); ++q) {
      ASSERT_GE(minimum_image(Vec2(s.position[q] - s.position[p]), s.box_size).norm(), 1.0) << p << " " << q;
    }
  }
  assign_random_velocities(s, 11);
  expect_valid_and_exact(s);
}

// One disk a thousand times faster than the rest crosses many cells between two events and
// hands its speed on through its collisions: every collision must still be the first of an
// all-pairs search (a scene that broke the parallel strips tried in the fifth session).
TEST(ElasticGas, AVeryFastDiskThroughASlowLatticeStaysExact) {
  ParticleState s = random_scene(100, 0.02, 4);
  s.velocity[37] = Vec2(0.3, 400.0);
  expect_every_collision_is_the_first(s, 1);
}

// The candidate filter eight lanes wide (AVX-512, where the CPU has it; a dilute gas's
// five-slot cells, two cells a lane group, a collision's two particles through one pass of the
// filter where they are listed in one cell, and its sweeps' test of a cell's slots), four (AVX)
// or two: the same run, bit for bit, in a dilute gas (five-slot cells, four slots a lane group)
// with crowded cells, and in dense ones (two-slot cells, two cells a lane group, four lanes at
// most), whose cells overflow as they mix.
void expect_lanes_run_as_two(const ParticleState& s, std::size_t min_collisions, bool dilute) {
  const auto run = [&](std::uint32_t lanes) {
    SimulationOptions o;
    o.log_merges = true;
    o.filter_lanes = lanes;
    ElasticGas gas(s, o);
    EXPECT_TRUE(gas.uses_cell_list());
    // Each run takes the path it names, as far as the CPU runs it.
    const std::uint32_t expected = lanes == 8 && dilute && eight_lanes_available() ? 8u
                                   : lanes >= 4 && four_lanes_available()          ? 4u
                                                                                   : 2u;
    EXPECT_EQ(gas.filter_lanes(), expected);
    EXPECT_EQ(gas.thermalize(4), StopReason::done);
    gas.validate();
    // node_pairs: the contact times computed, the candidates that passed the filter.
    const SimulationCounters& c = gas.counters();
    EXPECT_GT(c.node_pairs, 0u);
    EXPECT_LT(c.node_pairs, c.candidate_pairs);
    return std::make_tuple(gas.time(), gas.state(), gas.collisions(),
                           std::vector<std::uint64_t>{c.events, c.stale_events, c.refreshes, c.predictions, c.candidate_pairs,
                                                      c.node_pairs});
  };
  const auto [two_time, two_state, two_log, two_counts] = run(2);
  EXPECT_GT(two_log.size(), min_collisions);
  for (const std::uint32_t lanes : {4u, 8u}) {
    SCOPED_TRACE(testing::Message() << lanes << " lanes at most");
    const auto [wide_time, wide_state, wide_log, wide_counts] = run(lanes);
    ASSERT_EQ(wide_log.size(), two_log.size());
    for (std::size_t k = 0; k < wide_log.size(); ++k) {
      ASSERT_EQ(wide_log[k].time, two_log[k].time) << "collision " << k;
      ASSERT_EQ(wide_log[k].particle_i, two_log[k].particle_i) << "collision " << k;
      ASSERT_EQ(wide_log[k].particle_j, two_log[k].particle_j) << "collision " << k;
    }
    EXPECT_EQ(wide_time, two_time);
    EXPECT_EQ(wide_state.position, two_state.position);
    EXPECT_EQ(wide_state.velocity, two_state.velocity);
    EXPECT_EQ(wide_counts, two_counts);
  }
}

TEST(ElasticGas, EightFourAndTwoLaneFiltersRunTheSameGas) {
  ParticleState dilute = random_scene(3000, 0.02, 11);
  for (int k = 0; k < 40; ++k) dilute.position[k] = Vec2(1.0 + 1.2 * (k % 7), 1.0 + 1.2 * (k / 7));  // cells past five
  expect_lanes_run_as_two(dilute, 6000, true);
  expect_lanes_run_as_two(random_scene(2000, 0.3, 12), 4000, false);
  expect_lanes_run_as_two(random_scene(2000, 0.75, 13), 4000, false);
}

TEST(ElasticGas, ConservesEnergyAndMomentumAndBecomesMaxwellian) {
  SimulationOptions options;
  options.validate_every = 5000;
  const ParticleState start = random_scene(2500, 0.05, 11);
  ElasticGas gas(start, options);
  const double energy = gas.kinetic_energy();
  ASSERT_EQ(gas.thermalize(10), StopReason::done);
  EXPECT_GE(gas.counters().elastic_collisions, 2500u * 10 / 2);
  EXPECT_GT(gas.counters().refreshes, 0u);
  EXPECT_NEAR(gas.kinetic_energy(), energy, 1e-9 * energy);
  const ParticleState s = gas.state();
  Vec2 momentum = Vec2::Zero();
  double speed = 0.0, speed2 = 0.0;
  for (std::size_t p = 0; p < s.size(); ++p) {
    momentum += s.velocity[p];
    speed += s.velocity[p].norm();
    speed2 += s.velocity[p].squaredNorm();
    ASSERT_GE(s.position[p].x(), 0.0);
    ASSERT_LT(s.position[p].x(), s.box_size);
  }
  EXPECT_LT(momentum.norm(), 1e-10);
  speed /= 2500.0;
  speed2 /= 2500.0;
  EXPECT_NEAR(speed, std::sqrt(3.14159265358979 * speed2 / 4.0), 0.01);
  EXPECT_NEAR(speed, 0.36, 0.02);
}

TEST(ElasticGas, DenseHexagonalStartStaysFreeOfOverlaps) {
  SimulationOptions options;
  options.validate_every = 211;
  ElasticGas gas(random_scene(500, 0.85, 5, Lattice::hexagonal), options);
  EXPECT_EQ(gas.thermalize(10), StopReason::done);
}

// A run broken by a save and a load every few thousand events ends as the run without a
// break, bit for bit: a load lists the disks in their cells in index order, where the run
// had them in the order they came, so nothing may depend on that order (the sweeps take the
// disks of a tile in index order). Dilute, with sweeps, at nu = 0.1 (the same layout, more
// stepping disks a sweep), and crowded at nu = 0.3 (two-slot cells, margins, no sweeps).
TEST(ElasticGas, SaveAndLoadContinueBitForBit) {
  for (const double nu : {0.01, 0.1, 0.3}) {
    SCOPED_TRACE("nu " + std::to_string(nu));
    const ParticleState start = random_scene(3000, nu, 7);
    ElasticGas straight(start);
    ASSERT_EQ(straight.thermalize(10), StopReason::done);
    std::string saved = ElasticGas(start).save();
    std::unique_ptr<ElasticGas> resumed;
    int loads = 0;
    for (std::uint64_t until = 3001;; until += 3001) {
      SimulationOptions stop;
      stop.max_events = until;
      resumed = ElasticGas::load(saved, stop);
      ++loads;
      const StopReason reason = resumed->thermalize(10);
      if (reason == StopReason::done) break;
      ASSERT_EQ(reason, StopReason::max_events);
      saved = resumed->save();
    }
    EXPECT_GT(loads, 5);
    const ParticleState a = straight.state(), b = resumed->state();
    EXPECT_EQ(straight.time(), resumed->time());
    EXPECT_EQ(straight.counters().elastic_collisions, resumed->counters().elastic_collisions);
    EXPECT_EQ(straight.counters().events, resumed->counters().events);
    EXPECT_EQ(straight.counters().refreshes, resumed->counters().refreshes);
    EXPECT_EQ(straight.counters().predictions, resumed->counters().predictions);
    EXPECT_EQ(straight.counters().candidate_pairs, resumed->counters().candidate_pairs);
    EXPECT_EQ(straight.counters().node_pairs, resumed->counters().node_pairs);
    for (std::size_t p = 0; p < a.size(); ++p) {
      ASSERT_EQ(a.position[p], b.position[p]) << p;
      ASSERT_EQ(a.velocity[p], b.velocity[p]) << p;
    }
  }
}

// take_state() gives state() and frees the rest: on either engine the gas is then spent.
TEST(ElasticGas, TakeStateIsTheStateAndSpendsTheGas) {
  for (const ParticleState& start : {random_scene(800, 0.3, 4), random_scene(12, 0.5, 2)}) {
    ElasticGas gas(start);
    ASSERT_EQ(gas.thermalize(3), StopReason::done);
    const ParticleState before = gas.state();
    const ParticleState taken = gas.take_state();
    ASSERT_EQ(taken.size(), before.size());
    EXPECT_EQ(taken.box_size, before.box_size);
    for (std::size_t p = 0; p < taken.size(); ++p) {
      ASSERT_EQ(taken.position[p], before.position[p]) << p;
      ASSERT_EQ(taken.velocity[p], before.velocity[p]) << p;
    }
    EXPECT_THROW(gas.thermalize(4), std::logic_error);
    EXPECT_THROW(gas.save(), std::logic_error);
    EXPECT_THROW(gas.take_state(), std::logic_error);
  }
}

TEST(ElasticGas, DamagedStatesAreErrors) {
  ElasticGas gas(random_scene(200, 0.1, 3));
  const std::string saved = gas.save();
  EXPECT_THROW(ElasticGas::load(saved.substr(0, saved.size() / 2), {}), ArchiveError);
  EXPECT_THROW(ElasticGas::load(saved + "x", {}), ArchiveError);
  EXPECT_THROW(ElasticGas::load("nonsense", {}), ArchiveError);
  // A particle count the bytes cannot hold is refused before anything is sized by it (a
  // flipped byte once asked for 68 GB). The count follows the format tag, the cell-list tag
  // and the box.
  std::string many = saved;
  many[4 + 1 + 8 + 2] = '\x7f';  // 200 -> about 8.3e6 particles
  try {
    ElasticGas::load(many, {});
    ADD_FAILURE() << "a count beyond the bytes was loaded";
  } catch (const ArchiveError& e) {
    EXPECT_NE(std::string(e.what()).find("fewer bytes than particles"), std::string::npos) << e.what();
  }
  // Paths the engine cannot run: disk 0's anchor time far after now (it hung nearest()), its
  // anchor outside the box, its speed below the supported range. The disks follow the tag,
  // cell-list tag, box, count, time, target, counters, the two stall counts, the two sweep
  // times, the log flag and the vector's length.
  const std::size_t sweeps = 4 + 1 + 8 + 8 + 8 + 4 + sizeof(SimulationCounters) + 8 + 8;
  const std::size_t disk0 = sweeps + 8 + 8 + 1 + 8;
  // The value at byte `at` replaced: refused with `message`.
  const auto expect_refused = [&](std::size_t at, double value, const std::string& message) {
    std::string bad = saved;
    std::memcpy(bad.data() + at, &value, sizeof value);
    try {
      ElasticGas::load(bad, {});
      ADD_FAILURE() << value << " at byte " << at << " was loaded";
    } catch (const ArchiveError& e) {
      EXPECT_NE(std::string(e.what()).find(message), std::string::npos) << e.what();
    }
  };
  for (const auto& [offset, value] : {std::pair{32, 1e300}, std::pair{0, -5.0}, std::pair{16, 1e-300}}) {
    expect_refused(disk0 + offset, value, "malformed particle record");
  }
  // Sweep times a run cannot have: a negative interval, the next sweep before now, none
  // while the gas moves in cells with a margin.
  for (const auto& [offset, value] : {std::pair{0, -1.0}, std::pair{8, -1.0}, std::pair{8, kNever}}) {
    expect_refused(sweeps + offset, value, "malformed sweep times");
  }
  // States of the formats before the cells depended on the packing fraction ("GAS2"),
  // before the stall counts were saved ("GAS3"), before the sweeps ("GAS4") and before the
  // best contacts' runner-ups ("GAS5"), before the crowded gas's margins ("GAS6") and before
  // an interrupted first prediction was saved ("GAS7").
  for (const char digit : {'2', '3', '4', '5', '6', '7'}) {
    std::string earlier = saved;
    earlier[0] = digit;  // the tag's low byte: 0x47415338 -> 0x4741533N
    try {
      ElasticGas::load(earlier, {});
      ADD_FAILURE() << "a GAS" << digit << " state was loaded";
    } catch (const ArchiveError& e) {
      EXPECT_NE(std::string(e.what()).find(std::string("earlier format (GAS") + digit), std::string::npos) << e.what();
    }
  }
}

// Every byte of a saved gas flipped in turn (damage outside a checkpoint file, whose checksum
// would catch it): each load is an ArchiveError or a gas that runs a bounded number of events
// without a crash (the sanitizer build sees memory errors) or a hang. Flipped anchor times
// hung it before load() checked the paths.
TEST(ElasticGas, EveryFlippedByteIsAnErrorOrARunnableGas) {
  SimulationOptions first;
  first.max_events = 40;
  ParticleState start = make_lattice(60, 16.0, Lattice::square);
  assign_random_velocities(start, 7);
  ElasticGas gas(start, first);
  ASSERT_TRUE(gas.uses_cell_list());
  ASSERT_EQ(gas.thermalize(100), StopReason::max_events);
  const std::string saved = gas.save();
  SimulationOptions options;
  options.max_events = 1000;
  const std::size_t refused = testing_campaign::flip_every_byte(
      saved, [&](const std::string& damaged) { return ElasticGas::load(damaged, options); },
      [](ElasticGas& loaded) { loaded.thermalize(100); });
  EXPECT_GT(refused, saved.size() / 10);
}

TEST(ElasticGas, TinyBoxRunsOnTheGeneralEngine) {
  ElasticGas gas(random_scene(12, 0.5, 2));  // L is about 4.3: fewer than five cells per axis
  EXPECT_FALSE(gas.uses_cell_list());
  EXPECT_EQ(gas.thermalize(3), StopReason::done);
  auto again = ElasticGas::load(gas.save(), {});
  EXPECT_EQ(again->time(), gas.time());
}

// In a dilute gas disks change cells mostly in the sweeps, not as events of their own: a
// collision costs fewer than two events (the others: crossings of disks that run past their
// cell's margin before the next sweep, and stale contacts), where a crossing event for each
// cell entered cost about seven (N = 10^6, nu = 0.0078). The crowded gas has no sweeps.
TEST(ElasticGas, DiluteGasesChangeCellsInSweeps) {
  {
    ElasticGas gas(random_scene(5000, 0.01, 2));
    ASSERT_EQ(gas.thermalize(3), StopReason::done);
    const SimulationCounters& c = gas.counters();
    EXPECT_GT(c.refreshes, 3 * c.elastic_collisions);  // disks change cells often,
    EXPECT_LT(c.events, 2 * c.elastic_collisions);     // mostly not in events
  }
  ElasticGas crowded(random_scene(5000, 0.3, 2));
  ASSERT_EQ(crowded.thermalize(3), StopReason::done);
  const SimulationCounters& c = crowded.counters();
  EXPECT_EQ(c.events, c.elastic_collisions + c.stale_events + c.refreshes);  // every crossing an event
}

// The first prediction of every disk reports its progress every 65 536 disks, before any
// event, and the reports change nothing in the run.
TEST(ElasticGas, FirstPredictionReportsItsProgress) {
  const ParticleState start = random_scene(140000, 0.0078, 3);
  std::vector<Progress> reports;
  SimulationOptions limit;
  limit.max_events = 10000;
  ElasticGas gas(start, testing_first_prediction::recording(limit, reports));
  testing_first_prediction::expect_first_prediction(reports, "thermalize", 140000, 1, {65536, 131072});
  reports.clear();
  EXPECT_EQ(gas.thermalize(5), StopReason::max_events);
  ASSERT_FALSE(reports.empty());
  for (const Progress& p : reports) EXPECT_EQ(p.passes, 0);
  ElasticGas quiet(start, limit);
  EXPECT_EQ(quiet.thermalize(5), StopReason::max_events);
  const ParticleState a = gas.state(), b = quiet.state();
  EXPECT_EQ(gas.time(), quiet.time());
  for (std::size_t p = 0; p < a.size(); ++p) {
    ASSERT_EQ(a.position[p], b.position[p]) << p;
    ASSERT_EQ(a.velocity[p], b.velocity[p]) << p;
  }
}

// An interrupt stops the first prediction between two reports; thermalize() then stops
// before any event, and the state saved then continues, once loaded, as the uninterrupted
// gas (the counters too: the interrupted prediction's work is not counted).
TEST(ElasticGas, AnInterruptedFirstPredictionIsMadeAgainBeforeTheFirstEvent) {
  const ParticleState start = random_scene(140000, 0.0078, 3);
  SimulationOptions limit;
  limit.max_events = 10000;
  ElasticGas straight(start, limit);
  ASSERT_EQ(straight.thermalize(5), StopReason::max_events);

  std::atomic<bool> stop{false};
  std::size_t reports = 0;
  const SimulationOptions options = testing_first_prediction::interrupted_at_first_report(limit, stop, reports);
  ElasticGas interrupted(start, options);
  EXPECT_EQ(reports, 1u);
  EXPECT_EQ(interrupted.thermalize(5), StopReason::interrupted);
  EXPECT_EQ(reports, 1u);  // not made again while the interrupt stands
  EXPECT_EQ(interrupted.counters().events, 0u);
  EXPECT_EQ(interrupted.counters().predictions, 0u);
  EXPECT_THROW(interrupted.validate(), std::logic_error);
  const auto resumed = ElasticGas::load(interrupted.save(), limit);
  EXPECT_EQ(resumed->thermalize(5), StopReason::max_events);
  stop = false;
  EXPECT_EQ(interrupted.thermalize(5), StopReason::max_events);
  for (const ElasticGas* gas : {resumed.get(), &interrupted}) {
    EXPECT_EQ(gas->time(), straight.time());
    EXPECT_EQ(gas->counters().predictions, straight.counters().predictions);
    EXPECT_EQ(gas->counters().candidate_pairs, straight.counters().candidate_pairs);
    const ParticleState a = straight.state(), b = gas->state();
    for (std::size_t p = 0; p < a.size(); ++p) {
      ASSERT_EQ(a.position[p], b.position[p]) << p;
      ASSERT_EQ(a.velocity[p], b.velocity[p]) << p;
    }
  }
}

// A dilute gas's best contact found stale becomes its runner-up, which stays exact only if
// every contact found before it is the runner-up (or it is not known): gases in five-slot
// cells, thermalized first so that stale contacts are common, validated after every event
// (no two neighbours touch before the next event) and checked against the all-pairs search.
// (A runner-up taken, after a promotion, from a contact found later than the best passed the
// other scenes' checks; these four find it.)
TEST(ElasticGas, StaleBestContactsBecomeTheirRunnerUpsExactly) {
  for (std::uint64_t seed = 1; seed <= 4; ++seed) {
    SCOPED_TRACE("seed " + std::to_string(seed));
    ElasticGas first(random_scene(300, 0.05, seed, Lattice::hexagonal));
    ASSERT_EQ(first.thermalize(1), StopReason::done);
    expect_valid_and_exact(first.state(), 2, 1, 100);
  }
}

TEST(ElasticGas, EqualVelocitiesNeverCollide) {
  ParticleState s;
  s.box_size = 50.0;
  s.position = {Vec2(1, 1), Vec2(10, 20), Vec2(30, 7)};
  s.velocity = {Vec2(0.3, 0.1), Vec2(0.3, 0.1), Vec2(0.3, 0.1)};
  ElasticGas gas(s);
  ASSERT_TRUE(gas.uses_cell_list());
  EXPECT_EQ(gas.thermalize(1), StopReason::no_more_events);
  EXPECT_EQ(gas.counters().elastic_collisions, 0u);
}

TEST(ElasticGas, ExactlySimultaneousCollisionsAreAllApplied) {
  // Four head-on pairs on a line of the lattice, all touching at t = 4 exactly.
  ParticleState s;
  s.box_size = 80.0;
  for (int k = 0; k < 4; ++k) {
    s.position.push_back(Vec2(10.0 + 20.0 * k, 40.0));
    s.velocity.push_back(Vec2(0.5, 0.0));
    s.position.push_back(Vec2(19.0 + 20.0 * k, 40.0));
    s.velocity.push_back(Vec2(-0.5, 0.0));
  }
  SimulationOptions options;
  options.log_merges = true;
  options.validate_every = 1;
  ElasticGas gas(s, options);
  ASSERT_EQ(gas.thermalize(1), StopReason::done);
  ASSERT_EQ(gas.collisions().size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(gas.collisions()[k].time, 8.0);
    EXPECT_EQ(gas.collisions()[k].particle_i, 2 * k);  // in id order
  }
  const ParticleState after = gas.state();
  EXPECT_EQ(after.velocity[0], Vec2(-0.5, 0.0));
  EXPECT_EQ(after.velocity[1], Vec2(0.5, 0.0));
}

// Disks in contact everywhere (the square lattice at nu = pi/4, spacing 1) collide at t = 0
// without end: time never moves, so neither the collision target nor the crossing stall ends
// the run. It stalls after kSameTimeEventsBase + 100 N events at one time, at the same event
// in one strip or several, and on the general engine (which ran forever too).
TEST(ElasticGas, DisksInContactEverywhereStallInsteadOfCollidingForever) {
  ParticleState s = make_lattice(400, box_size_for(400, kSquareLatticeLimit), Lattice::square);
  assign_random_velocities(s, 3);
  std::uint64_t serial_events = 0;
  std::string serial_state;
  for (const std::uint32_t strips : {1u, 2u}) {
    SimulationOptions options;
    options.gas_strips = strips;
    ElasticGas gas(s, options);
    ASSERT_TRUE(gas.uses_cell_list());
    EXPECT_EQ(gas.strip_runs().strips, strips);
    EXPECT_EQ(gas.thermalize(5), StopReason::stalled) << strips << " strips";
    EXPECT_EQ(gas.time(), 0.0);
    EXPECT_EQ(gas.counters().events, 100'000u + 100u * 400u + 1u) << strips << " strips";
    const ParticleState after = gas.state();
    const std::string bytes(reinterpret_cast<const char*>(after.velocity.data()), after.velocity.size() * sizeof(Vec2));
    if (strips == 1) {
      serial_events = gas.counters().events;
      serial_state = bytes;
    } else {
      EXPECT_EQ(gas.counters().events, serial_events);
      EXPECT_EQ(bytes, serial_state) << "the strips stalled elsewhere than the serial gas";
    }
  }
  Simulation general(s, CollisionRule::elastic);
  EXPECT_EQ(general.thermalize(5), StopReason::stalled);
  EXPECT_EQ(general.time(), 0.0);
}

// A campaign of random gases (tests/campaign.hpp): 60 to 400 disks at packing fractions from
// 0.005 to 0.85 (or the nearest below that the lattice holds) on a square or hexagonal
// lattice, or the same gas after a first thermalization (disks anywhere, cells crowded as
// chance makes them), some with one disk 10 to 1000 times faster than the rest. Each is
// validated after every event until every disk has collided twice, then its first 150
// collisions are checked against the all-pairs search.
TEST(ElasticGas, RandomCampaign) {
  testing_campaign::run_scenes(testing_campaign::campaign(), [](std::uint64_t seed) {
    testing_campaign::CampaignRng rng(seed, 0x9a5'ca3e'a16eULL);
    const auto n = static_cast<std::size_t>(rng.between(60, 400));
    double nu = rng.log_uniform(0.005, 0.85);
    const Lattice lattice = nu >= kSquareLatticeLimit || rng.chance(0.5) ? Lattice::hexagonal : Lattice::square;
    const bool mixed = rng.chance(0.5);
    const bool fast = rng.chance(0.2);
    ParticleState s = testing_campaign::fitting_lattice(n, nu, lattice);
    assign_random_velocities(s, rng.bits());
    if (mixed) {
      ElasticGas first(std::move(s));
      ASSERT_EQ(first.thermalize(1), StopReason::done);
      s = first.state();
    }
    if (fast) s.velocity[rng.between(0, n - 1)] *= rng.log_uniform(10.0, 1000.0);
    SCOPED_TRACE("N " + std::to_string(n) + ", nu " + std::to_string(nu) + ", " +
                 to_string(lattice) + (mixed ? ", mixed first" : "") + (fast ? ", one fast disk" : ""));
    expect_valid_and_exact(s, 2, 1, 150);
  });
}

}  // namespace
}  // namespace fractal
