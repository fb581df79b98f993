// The `simulate` subcommand: builds the initial state, thermalizes, aggregates and writes
// every output. Options arrive validated by the command line (main.cpp).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include <atomic>
#include <chrono>
#include <functional>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <vector>

#include "fractal/initial_state.hpp"
#include "fractal/elastic_gas.hpp"
#include "fractal/output_files.hpp"
#include "fractal/simulation.hpp"
#include "progress_line.hpp"

namespace fractal::cli {

struct SimulateOptions {
  std::size_t particles = 10000;
  std::optional<double> packing_fraction;  // default 0.0078 when no box size is given
  std::optional<double> box_size;
  std::uint64_t seed = 1;
  Lattice lattice = Lattice::square;
  std::uint32_t thermalize_collisions = 10;
  std::string initial_file;
  int threads = 1;
  std::uint32_t gas_strips = 0;  // SimulationOptions::gas_strips
  std::uint32_t gas_filter_lanes = 8;  // SimulationOptions::filter_lanes
  std::string out = "out";
  bool log_merges = false;
  bool quiet = false;
  double max_time = std::numeric_limits<double>::infinity();  // aggregation time limit
  std::uint64_t max_events = UINT64_MAX;                      // per phase
  std::uint64_t validate_every = 0;                           // 0: no validation mode
  const std::atomic<bool>* interrupt = nullptr;               // set by SIGINT/SIGTERM
  std::string checkpoint;                                     // "" : no checkpoints
  double checkpoint_every = 600.0;                            // wall-clock seconds
  // Snapshots into out/snapshots/ (SimulationOptions::snapshot_clusters, snapshot_times).
  std::vector<std::uint32_t> snapshots_at_clusters;
  std::vector<double> snapshots_at_times;
  // Where the run's files are staged until they are all written (run_simulate and
  // run_resume set it); null: each is written at once.
  StagedFiles* outputs = nullptr;
};

// What `resume` may change about a run; the rest comes from the checkpoint.
struct ResumeOverrides {
  std::string out;  // "" : the run's own output directory
  int threads = 1;
  std::uint32_t gas_strips = 0;
  std::uint32_t gas_filter_lanes = 8;
  bool quiet = false;
  double max_time = std::numeric_limits<double>::infinity();
  std::uint64_t max_events = UINT64_MAX;
  std::uint64_t validate_every = 0;
  double checkpoint_every = 600.0;
  const std::atomic<bool>* interrupt = nullptr;
};

// A scene run to the end of aggregation: what simulate writes and speedup times.
struct SceneRun {
  ParticleState initial;  // the state at the start of aggregation (emptied once an engine holds it)
  std::unique_ptr<Simulation> sim;  // null when thermalization was interrupted
  std::unique_ptr<ElasticGas> gas;  // the elastic phase while it runs (particles in `order`)
  std::vector<std::uint32_t> order;
  StopReason stop = StopReason::done;
  StopReason thermal_stop = StopReason::done;
  SimulationCounters thermal_counters;
  ElasticGas::StripRuns thermal_strips;  // this process's part of the elastic phase
  std::uint32_t gas_filter_lanes = 0;     // ElasticGas::filter_lanes() (0: no gas ran in this process)
  double thermalize_seconds = 0.0;
  double aggregate_seconds = 0.0;
  double thermal_parallel_seconds = 0.0;
  double aggregate_parallel_seconds = 0.0;  // the earlier processes' (a resumed run), from the checkpoint
  // Wall time of the run's earlier processes, each up to the checkpoint the next resumed
  // from; this process's start; and the running phase's start (time_point{} between phases):
  // what a checkpoint taken in the middle of a phase records of its times.
  double earlier_seconds = 0.0;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();
  std::chrono::steady_clock::time_point phase_started{};
  std::size_t particles = 0;
  double box_size = 0.0;
  double mean_speed_initial = 0.0;
  bool resumed = false;
  // The snapshots written, in the order taken: files, time, clusters and the mass-radius fit
  // over their clusters (summary.json "snapshots" and "observables").
  nlohmann::ordered_json snapshots = nlohmann::ordered_json::array();
  nlohmann::ordered_json snapshot_mass_radius = nlohmann::ordered_json::array();
  double snapshot_seconds = 0.0;  // writing and measuring them, inside aggregate_seconds
};

// Builds the initial state, thermalizes and aggregates; on_start (if set) sees the number
// of particles once the initial state is built or read, before anything else runs, and
// on_initial (if set) the state at the start of aggregation. Throws InputError for errors
// the user caused.
SceneRun run_scene(const SimulateOptions& options, ProgressLine& progress,
                   const std::function<void(const ParticleState&)>& on_initial = {},
                   const std::function<void(std::size_t)>& on_start = {});

// Aggregation from r.initial (writing it through on_initial first) into r.sim.
void aggregate_scene(const SimulateOptions& options, SceneRun& run, ProgressLine& progress,
                     const std::function<void(const ParticleState&)>& on_initial);

// A warning on stderr when the aggregation stopped before one cluster for another reason
// than an interrupt.
void warn_if_unfinished(const SceneRun& run);

// What run_simulate and run_resume return besides 0 (every output written, the run not
// interrupted): an interrupt stopped the run after its outputs were written, or during
// thermalization, before there were any (an interrupt after the last event is no stop).
constexpr int kInterruptedWithOutputs = 4;
constexpr int kInterruptedBeforeOutputs = 1;

// Returns 0 when every output was written, kInterruptedWithOutputs or
// kInterruptedBeforeOutputs after an interrupt; throws InputError for errors the user caused.
int run_simulate(const SimulateOptions& options);

// Continues the run saved in a checkpoint to its end (or the next stop) and writes every
// output, as the uninterrupted run would have: the same state hash.
int run_resume(const std::string& checkpoint, const ResumeOverrides& overrides);

}  // namespace fractal::cli
