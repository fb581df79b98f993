// Checkpoints: a run saved part way and continued (with another thread count) ends in the
// same state as the run without a break; damaged checkpoint files are clear errors.
#include "fractal/checkpoint.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <memory>
#include <unistd.h>

#include "fractal/archive.hpp"
#include "fractal/elastic_gas.hpp"
#include "fractal/initial_state.hpp"
#include "fractal/simulation.hpp"
#include "campaign.hpp"

namespace fractal {
namespace {

ParticleState scene(std::size_t n, double nu) {
  ParticleState s = make_lattice(n, box_size_for(n, nu), Lattice::square);
  assign_random_velocities(s, 21);
  return s;
}

TEST(SaveLoad, ContinuingFromAnyStopGivesTheSameRun) {
  const ParticleState start = scene(4000, 0.2);
  SimulationOptions options;
  options.log_merges = true;
  Simulation whole(start, CollisionRule::sticking, options);
  whole.aggregate();
  const std::uint64_t events = whole.counters().events;
  for (const std::uint64_t stop_after : {std::uint64_t{1}, events / 3, events - 2}) {
    SimulationOptions limited = options;
    limited.max_events = stop_after;
    Simulation first(start, CollisionRule::sticking, limited);
    ASSERT_EQ(first.aggregate(), StopReason::max_events);
    const std::string bytes = first.save();
    const tbb::global_control threads(tbb::global_control::max_allowed_parallelism, 2);
    std::unique_ptr<Simulation> rest = Simulation::load(bytes, SimulationOptions{});
    ASSERT_EQ(rest->aggregate(), StopReason::done);
    EXPECT_EQ(rest->state_hash(), whole.state_hash()) << "stopped after " << stop_after;
    EXPECT_EQ(rest->merges().size(), whole.merges().size());
    ASSERT_EQ(rest->time_series().size(), whole.time_series().size());
    for (std::size_t i = 0; i < whole.time_series().size(); ++i) {
      EXPECT_EQ(rest->time_series()[i].time, whole.time_series()[i].time);
      EXPECT_EQ(rest->time_series()[i].weight_average_cluster_size,
                whole.time_series()[i].weight_average_cluster_size);
    }
    rest->validate();  // includes the sum of S^2 derived on load
  }
}

// The counters travel with the state, the narrow phase's node pairs included (they are
// counted in the threads' scratches: until the forty-second session a load started them
// from 0, and a resumed run reported only its own). On one thread, where the count does not
// depend on how the threads met (README, determinism).
TEST(SaveLoad, CountersTravelWithTheState) {
  const tbb::global_control one(tbb::global_control::max_allowed_parallelism, 1);
  const ParticleState start = scene(4000, 0.05);
  Simulation whole(start, CollisionRule::sticking);
  ASSERT_EQ(whole.aggregate(), StopReason::done);
  SimulationOptions limited;
  limited.max_events = whole.counters().events / 2;
  Simulation first(start, CollisionRule::sticking, limited);
  ASSERT_EQ(first.aggregate(), StopReason::max_events);
  std::unique_ptr<Simulation> rest = Simulation::load(first.save(), SimulationOptions{});
  ASSERT_EQ(rest->aggregate(), StopReason::done);
  const SimulationCounters &a = whole.counters(), &b = rest->counters();
  EXPECT_GT(a.node_pairs, 0u);
  EXPECT_EQ(b.node_pairs, a.node_pairs);
  EXPECT_EQ(b.candidate_pairs, a.candidate_pairs);
  EXPECT_EQ(b.predictions, a.predictions);
  EXPECT_EQ(b.events, a.events);
  EXPECT_EQ(b.merges, a.merges);
}

// Runs whose stall checks end them, stopped part way (max_events) and continued from the
// saved bytes, stop at the same event as without the break: the checks' counts travel with
// the state (they started again at each load, so a resumed run stopped later, at another
// time). Disks in contact everywhere collide at t = 0 without end (the gas on its cell list,
// in one strip or two, and on the general engine); three clusters of one velocity only
// refresh, until the motion check ends the aggregation.
template <class Run, class Load>
void expect_a_break_moves_no_stall(std::uint64_t stop_after, Run run, Load load) {
  SimulationOptions unlimited;
  auto whole = load(nullptr, unlimited);
  const StopReason reason = run(*whole);
  ASSERT_TRUE(reason == StopReason::stalled || reason == StopReason::no_more_events) << to_string(reason);
  const std::uint64_t events = whole->counters().events;
  ASSERT_GT(events, stop_after);
  SimulationOptions limited;
  limited.max_events = stop_after;
  auto first = load(nullptr, limited);
  ASSERT_EQ(run(*first), StopReason::max_events);
  const std::string bytes = first->save();
  auto rest = load(&bytes, unlimited);
  EXPECT_EQ(run(*rest), reason);
  EXPECT_EQ(rest->counters().events, events) << "the resumed run stalled at another event";
  EXPECT_EQ(rest->time(), whole->time());
}

TEST(SaveLoad, AResumedRunStallsWhereTheRunWithoutABreakDoes) {
  ParticleState touching = make_lattice(400, box_size_for(400, kSquareLatticeLimit), Lattice::square);
  assign_random_velocities(touching, 3);
  const auto thermalize = [](auto& gas) { return gas.thermalize(5); };
  for (const std::uint32_t strips : {1u, 2u}) {
    SCOPED_TRACE(std::to_string(strips) + " strips");
    expect_a_break_moves_no_stall(90'000, thermalize, [&](const std::string* bytes, SimulationOptions o) {
      o.gas_strips = strips;
      return bytes != nullptr ? ElasticGas::load(*bytes, o) : std::make_unique<ElasticGas>(touching, o);
    });
  }
  SCOPED_TRACE("general engine");
  expect_a_break_moves_no_stall(90'000, thermalize, [&](const std::string* bytes, SimulationOptions o) {
    return bytes != nullptr ? Simulation::load(*bytes, o) : std::make_unique<Simulation>(touching, CollisionRule::elastic, o);
  });
  ParticleState together;
  together.box_size = 30.0;
  together.position = {Vec2(5, 5), Vec2(15, 5), Vec2(5, 15)};
  together.velocity.assign(3, Vec2(0.3, 0.2));
  expect_a_break_moves_no_stall(
      40'000, [](Simulation& sim) { return sim.aggregate(); },
      [&](const std::string* bytes, SimulationOptions o) {
        return bytes != nullptr ? Simulation::load(*bytes, o)
                                : std::make_unique<Simulation>(together, CollisionRule::sticking, o);
      });
}

// A campaign (tests/campaign.hpp): random aggregations of 300 to 5000 particles at packing
// fractions from 0.005 to 0.7 (square or hexagonal lattice), each stopped one to three times
// at random events, saved and loaded under a thread limit drawn for each leg (1, 2, 4 or 8;
// with more than one the engine's predictions take their parallel path, as --threads sets
// it) and a near-list size drawn for each leg: the run that goes on through the breaks ends
// as the serial run without them (a limit of one thread), every merge bit for bit, the time
// series and the state hash.
TEST(SaveLoad, RandomCampaign) {
  const testing_campaign::Campaign c = testing_campaign::campaign();
  std::uint64_t parallel_scenes = 0;
  testing_campaign::run_scenes(c, [&](std::uint64_t seed) {
    testing_campaign::CampaignRng rng(seed, 0xc4ec'4b01'07ULL);
    const auto n = static_cast<std::size_t>(rng.log_uniform(300.0, 5000.0));
    double nu = rng.log_uniform(0.005, 0.7);
    const Lattice lattice = rng.chance(0.5) ? Lattice::hexagonal : Lattice::square;
    ParticleState start = testing_campaign::fitting_lattice(n, nu, lattice);
    assign_random_velocities(start, rng.bits());
    const auto breaks = static_cast<int>(rng.between(1, 3));
    SCOPED_TRACE("N " + std::to_string(n) + ", nu " + std::to_string(nu) + ", " + to_string(lattice) + ", " +
                 std::to_string(breaks) + " breaks");
    SimulationOptions options;
    options.log_merges = true;
    std::unique_ptr<Simulation> whole;
    {
      const tbb::global_control serial(tbb::global_control::max_allowed_parallelism, 1);
      whole = std::make_unique<Simulation>(start, CollisionRule::sticking, options);
      ASSERT_EQ(whole->aggregate(), StopReason::done);
      ASSERT_EQ(whole->counters().parallel_predictions, 0u);
    }
    const std::uint64_t events = whole->counters().events;
    std::unique_ptr<Simulation> run = std::make_unique<Simulation>(start, CollisionRule::sticking, options);
    std::uint64_t stop_at = 0;
    for (int k = 0; k <= breaks; ++k) {
      SimulationOptions leg = options;
      leg.near_list_size = static_cast<std::uint32_t>(rng.between(0, 64));
      stop_at = k == breaks ? UINT64_MAX : stop_at + rng.between(1, (events - stop_at) / 2 + 1);
      leg.max_events = stop_at;
      const auto threads = static_cast<std::size_t>(1) << rng.between(0, 3);
      const std::string bytes = run->save();
      const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
      run = Simulation::load(bytes, leg);
      ASSERT_EQ(run->aggregate(), k == breaks ? StopReason::done : StopReason::max_events)
          << "leg " << k << " on " << threads << " threads to event " << stop_at;
    }
    if (run->counters().parallel_predictions > 0) ++parallel_scenes;
    run->validate();
    ASSERT_EQ(run->state_hash(), whole->state_hash());
    ASSERT_EQ(run->merges().size(), whole->merges().size());
    for (std::size_t k = 0; k < whole->merges().size(); ++k) {
      const MergeRecord &a = run->merges()[k], &b = whole->merges()[k];
      ASSERT_TRUE(std::memcmp(&a.time, &b.time, sizeof a.time) == 0 && a.particle_i == b.particle_i &&
                  a.particle_j == b.particle_j && a.cluster_size == b.cluster_size)
          << "merge " << k;
    }
    ASSERT_EQ(run->time_series().size(), whole->time_series().size());
    for (std::size_t k = 0; k < whole->time_series().size(); ++k) {
      ASSERT_EQ(run->time_series()[k].time, whole->time_series()[k].time) << "sample " << k;
      ASSERT_EQ(run->time_series()[k].weight_average_cluster_size, whole->time_series()[k].weight_average_cluster_size)
          << "sample " << k;
    }
  });
  std::printf("campaign: %llu scenes from seed %llu, %llu with parallel predictions\n",
              static_cast<unsigned long long>(c.scenes), static_cast<unsigned long long>(c.first_seed),
              static_cast<unsigned long long>(parallel_scenes));
}

TEST(SaveLoad, AContinuedRunTakesOnlyTheSnapshotsStillAhead) {
  const ParticleState start = scene(2000, 0.1);
  std::vector<std::size_t> whole_counts, first_counts, rest_counts;
  auto options_into = [](std::vector<std::size_t>& counts) {
    SimulationOptions o;
    o.snapshot_clusters = {2000, 1000, 200, 10};
    o.snapshot = [&counts](const Snapshot& s) { counts.push_back(s.clusters); };
    return o;
  };
  Simulation whole(start, CollisionRule::sticking, options_into(whole_counts));
  whole.aggregate();
  ASSERT_EQ(whole_counts, (std::vector<std::size_t>{2000, 1000, 200, 10}));
  SimulationOptions limited = options_into(first_counts);
  limited.max_events = whole.counters().events / 2;
  Simulation first(start, CollisionRule::sticking, limited);
  ASSERT_EQ(first.aggregate(), StopReason::max_events);
  std::unique_ptr<Simulation> rest = Simulation::load(first.save(), options_into(rest_counts));
  ASSERT_EQ(rest->aggregate(), StopReason::done);
  EXPECT_EQ(rest->state_hash(), whole.state_hash());
  ASSERT_FALSE(first_counts.empty());
  std::vector<std::size_t> joined = first_counts;
  joined.insert(joined.end(), rest_counts.begin(), rest_counts.end());
  EXPECT_EQ(joined, whole_counts);
}

// Saved bytes are the run's alone, not what the heap held before: a save writes records as
// raw bytes, and bytes no field names (padding) would carry the old contents of the memory
// (as MergeRecord's last four and TimeSample's bytes 12-15 did, flagged by valgrind in
// checkpoints). The heap is filled with a pattern first, then the same runs are saved again.
// (This thread's heap only; under AddressSanitizer, which fills new blocks itself, it may
// pass whatever the padding holds: valgrind is the thorough check.)
void dirty_the_heap() {
  std::vector<std::unique_ptr<char[]>> blocks;
  for (std::size_t size = 16; size <= (std::size_t{1} << 22); size *= 2) {
    for (int k = 0; k < 8; ++k) {
      blocks.emplace_back(new char[size]);
      std::memset(blocks.back().get(), 0xa5, size);
      asm volatile("" : : "r"(blocks.back().get()) : "memory");  // the stores must happen
    }
  }
}

std::vector<std::string> saves_of_runs() {
  std::vector<std::string> saves;
  for (const double nu : {0.01, 0.3}) {
    SimulationOptions options;
    options.log_merges = true;
    options.max_events = 4000;
    ElasticGas gas(scene(2000, nu), options);
    gas.thermalize(2);
    saves.push_back(gas.save());
    options.max_events = 1500;
    Simulation sticking(gas.state(), CollisionRule::sticking, options);
    sticking.aggregate();
    saves.push_back(sticking.save());
  }
  return saves;
}

TEST(SaveLoad, SavedBytesDoNotDependOnWhatTheHeapHeld) {
  const std::vector<std::string> clean = saves_of_runs();
  dirty_the_heap();
  const std::vector<std::string> dirty = saves_of_runs();
  ASSERT_EQ(clean.size(), dirty.size());
  for (std::size_t k = 0; k < clean.size(); ++k) EXPECT_TRUE(clean[k] == dirty[k]) << "save " << k;
}

TEST(SaveLoad, AnotherStateFormatIsNamed) {
  Simulation sim(scene(100, 0.1), CollisionRule::sticking);
  std::string bytes = sim.save();
  const std::uint32_t old_format = 1;
  std::memcpy(bytes.data(), &old_format, sizeof old_format);
  try {
    Simulation::load(bytes, {});
    FAIL() << "loaded a state of another format";
  } catch (const ArchiveError& e) {
    EXPECT_NE(std::string(e.what()).find("state format 1"), std::string::npos) << e.what();
  }
}

TEST(SaveLoad, TruncatedStateIsAnArchiveError) {
  Simulation sim(scene(500, 0.1), CollisionRule::sticking);
  const std::string bytes = sim.save();
  for (const std::size_t keep : {std::size_t{0}, std::size_t{3}, bytes.size() / 2, bytes.size() - 1}) {
    EXPECT_THROW(Simulation::load(std::string_view(bytes).substr(0, keep), {}), ArchiveError) << keep;
  }
}

// Every byte of a saved aggregation flipped in turn (as a state damaged outside a checkpoint
// file, whose checksum would catch it): each load is an ArchiveError or a state that runs.
// Before load() checked the trees, member lists and speeds, flips made SEGVs in the tree
// code, heap overflows in the narrow phase and endless loops. Only what the run may do
// with a state that passed is checked here: run a bounded number of events without a crash
// (the sanitizer build sees the memory errors) or a hang.
TEST(SaveLoad, EveryFlippedByteIsAnErrorOrARunnableState) {
  SimulationOptions first;
  first.max_events = 40;
  Simulation sim(scene(30, 0.2), CollisionRule::sticking, first);
  sim.aggregate();
  const std::string bytes = sim.save();
  SimulationOptions options;
  options.max_events = 1000;
  const std::size_t refused = testing_campaign::flip_every_byte(
      bytes, [&](const std::string& damaged) { return Simulation::load(damaged, options); },
      [](Simulation& loaded) { loaded.aggregate(); });
  EXPECT_GT(refused, bytes.size() / 4);  // the checks do refuse much of it
}

class CheckpointFile : public ::testing::Test {
 protected:
  void SetUp() override {
    path_ = ::testing::TempDir() + "fractal_checkpoint_" + std::to_string(::getpid()) + ".ckpt";
  }
  void TearDown() override { std::remove(path_.c_str()); }
  std::string contents() const {
    std::ifstream in(path_, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  }
  void overwrite(const std::string& bytes) const { std::ofstream(path_, std::ios::binary) << bytes; }
  std::string error() const {
    try {
      read_checkpoint(path_);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  std::string path_;
};

TEST_F(CheckpointFile, RoundTrips) {
  write_checkpoint(path_, {"{\"a\":1}", std::string("state\0bytes", 11), "order"});
  const Checkpoint c = read_checkpoint(path_);
  EXPECT_EQ(c.context, "{\"a\":1}");
  EXPECT_EQ(c.state, std::string("state\0bytes", 11));
  EXPECT_EQ(c.extra, "order");
}

// A state written straight into the file (in pieces, some larger than the write buffer of
// 1 MiB) makes the same file as the state saved in memory first: engines that save into
// the checkpoint as they go (the aggregation's, the elastic gas's) hold no copy of it.
TEST_F(CheckpointFile, AStateWrittenAsItIsSavedMakesTheSameFile) {
  const std::string big(3 << 20, 'b');
  const auto save = [&](ArchiveWriter& out) {
    out.value(std::uint32_t{7});
    out.string(big);
    out.vector(std::vector<double>{1.5, -2.0});
    out.raw("tail");
  };
  ArchiveWriter in_memory;
  save(in_memory);
  write_checkpoint(path_, {"{\"a\":1}", in_memory.bytes(), "order"});
  const std::string saved_first = contents();
  write_checkpoint(path_, "{\"a\":1}", save, "order");
  EXPECT_EQ(contents(), saved_first);
  EXPECT_EQ(read_checkpoint(path_).state, in_memory.bytes());
  // And the engines' own: the aggregation's state and the gas's, with their saved bytes.
  Simulation sim(scene(2000, 0.05), CollisionRule::sticking);
  write_checkpoint(path_, "{}", [&](ArchiveWriter& out) { sim.save(out); }, "");
  EXPECT_EQ(read_checkpoint(path_).state, sim.save());
  ElasticGas gas(scene(2000, 0.05));
  write_checkpoint(path_, "{}", [&](ArchiveWriter& out) { gas.save(out); }, "x");
  EXPECT_EQ(read_checkpoint(path_).state, gas.save());
  ElasticGas tiny(scene(12, 0.5));  // L about 4.3: on the general engine, its state nested in the gas's
  ASSERT_FALSE(tiny.uses_cell_list());
  write_checkpoint(path_, "{}", [&](ArchiveWriter& out) { tiny.save(out); }, "");
  EXPECT_EQ(read_checkpoint(path_).state, tiny.save());
}

// A resume leaves the state in the file until the engine reads it from there: the same
// engine as from the bytes in memory.
TEST_F(CheckpointFile, AStateLeftInTheFileLoadsFromThere) {
  SimulationOptions limited;
  limited.max_events = 3000;
  Simulation first(scene(3000, 0.05), CollisionRule::sticking, limited);
  ASSERT_EQ(first.aggregate(), StopReason::max_events);
  const std::string saved = first.save();
  write_checkpoint(path_, {"{\"b\":2}", saved, "order"});
  const Checkpoint lazy = read_checkpoint(path_, false);
  EXPECT_EQ(lazy.context, "{\"b\":2}");
  EXPECT_EQ(lazy.extra, "order");
  EXPECT_TRUE(lazy.state.empty());
  EXPECT_EQ(lazy.state_size, saved.size());
  std::unique_ptr<Simulation> from_file;
  load_checkpoint_state(path_, lazy, [&](ArchiveReader& in) { from_file = Simulation::load(in, SimulationOptions{}); });
  const auto from_memory = Simulation::load(saved, SimulationOptions{});
  ASSERT_EQ(from_file->aggregate(), StopReason::done);
  ASSERT_EQ(from_memory->aggregate(), StopReason::done);
  EXPECT_EQ(from_file->state_hash(), from_memory->state_hash());
  // Read with its state, the same call loads it from memory.
  std::unique_ptr<Simulation> again;
  load_checkpoint_state(path_, read_checkpoint(path_), [&](ArchiveReader& in) { again = Simulation::load(in, SimulationOptions{}); });
  ASSERT_EQ(again->aggregate(), StopReason::done);
  EXPECT_EQ(again->state_hash(), from_memory->state_hash());
  // A reader over a file refuses to run past the state, as one over bytes does.
  overwrite(contents().substr(0, 100));
  EXPECT_THROW(load_checkpoint_state(path_, lazy, [&](ArchiveReader& in) { Simulation::load(in, SimulationOptions{}); }),
               InputError);
}

TEST_F(CheckpointFile, DamageIsDetected) {
  write_checkpoint(path_, {"{}", std::string(1000, 'x'), ""});
  const std::string good = contents();
  overwrite(good.substr(0, good.size() - 10));
  EXPECT_NE(error().find("truncated"), std::string::npos) << error();
  std::string flipped = good;
  flipped[600] ^= 0x20;
  overwrite(flipped);
  EXPECT_NE(error().find("checksum"), std::string::npos) << error();
  overwrite("x,y,vx,vy\n1,2,3,4\n");
  EXPECT_NE(error().find("not a fractal-ed checkpoint"), std::string::npos) << error();
  overwrite("");
  EXPECT_NE(error().find("not a fractal-ed checkpoint"), std::string::npos) << error();
  EXPECT_EQ(error().find('\n'), std::string::npos);
}

}  // namespace
}  // namespace fractal
