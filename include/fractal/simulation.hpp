// The serial event loop: pops the next event, drops stale ones, applies the collision rule
// to the clusters involved and re-predicts only those. Invariant: every future contact of
// two clusters is in the queue (DESIGN.md §3, the window argument in broad_phase.hpp).
#pragma once

#include <atomic>
#include <cstdint>
#include <limits>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "fractal/particle_state.hpp"

namespace fractal {

enum class CollisionRule : std::uint8_t { elastic, sticking };

// Why a phase ended.
enum class StopReason : std::uint8_t {
  done,            // thermalized / one cluster left
  no_more_events,  // nothing can ever touch again
  stalled,         // no collision for a long run of events (see Simulation::stall_events)
  max_events,      // limit reached
  size_reached,    // a cluster reached SimulationOptions::stop_at_cluster_size
  max_time,        // the next event lies beyond SimulationOptions::max_time
  interrupted,     // *SimulationOptions::interrupt became true (e.g. SIGINT)
};

const char* to_string(StopReason reason);

class ArchiveReader;
class ArchiveWriter;

struct SimulationCounters {
  std::uint64_t events = 0;            // popped, stale included
  std::uint64_t stale_events = 0;      // popped and dropped
  std::uint64_t elastic_collisions = 0;
  std::uint64_t merges = 0;
  std::uint64_t refreshes = 0;
  std::uint64_t predictions = 0;       // cluster re-predictions
  std::uint64_t candidate_pairs = 0;   // narrow phases run
  std::uint64_t node_pairs = 0;        // narrow-phase node pairs visited
  std::uint64_t grid_rebuilds = 0;
  std::uint64_t parallel_predictions = 0;  // re-predictions run on the task pool
  std::uint64_t dropped_stale_events = 0;  // stale, dropped unpopped (at halvings of the clusters)
  std::uint64_t near_lists_built = 0;      // near lists of nearly resting large pairs (SimulationOptions)
  std::uint64_t near_list_pairs = 0;       // particle pairs tested from near lists instead of tree searches
};

struct TimeSample {
  double time = 0.0;
  std::uint32_t clusters = 0;
  std::uint32_t unused = 0;  // what would be padding, always 0 (as MergeRecord::unused)
  double mean_cluster_size = 0.0;            // number average N / M
  double weight_average_cluster_size = 0.0;  // sum S^2 / sum S over clusters (sum S = N)
  double kinetic_energy_per_particle = 0.0;
};
static_assert(sizeof(TimeSample) == 40);

// A configuration taken during aggregation for SimulationOptions::snapshot: the state at
// `time`, after every event at or before it.
struct Snapshot {
  enum class Trigger : std::uint8_t { clusters, time };
  Trigger trigger = Trigger::clusters;
  std::uint32_t requested_clusters = 0;  // the snapshot_clusters value (clamped to N) that fired
  double requested_time = 0.0;           // the snapshot_times value that fired
  double time = 0.0;
  std::size_t clusters = 0;
  ParticleState state;                   // positions wrapped into [0, L), velocities
  std::vector<std::uint32_t> cluster_of;  // as Simulation::cluster_ids()
};

struct Progress {
  const char* phase = "";
  double time = 0.0;
  std::size_t clusters = 0;
  std::uint64_t events = 0;
  std::uint64_t collisions = 0;  // elastic collisions or merges, by phase
  // Before a phase's first event, while every particle's (or cluster's) first contacts are
  // predicted: `predicted` of `clusters` done in pass `pass` of `passes` (0 passes: a report
  // between events).
  std::size_t predicted = 0;
  int pass = 0, passes = 0;
};

struct SimulationOptions {
  bool log_merges = false;
  // The elastic gas in strips of cell rows, run in parallel, each at least 8 rows (0: one
  // strip per thread, counting the task arena's threads within oneTBB's global limit, each
  // at least 64 rows; 1: serial). Any number of strips gives the same run, bit for bit.
  std::uint32_t gas_strips = 0;
  // The widest the elastic gas's candidate filter may be: 8 lanes where the CPU runs AVX-512
  // (a dilute gas's five-slot cells; its sweeps test each cell's slots in one go too), 4 where
  // it runs AVX, else 2; or 4 or 2 at most. Any gives the same run, bit for bit.
  std::uint32_t filter_lanes = 8;
  std::uint64_t max_events = UINT64_MAX;
  // The phase stops before the first event later than this time; the state is then
  // reported at this time.
  double max_time = std::numeric_limits<double>::infinity();
  // Checked before every event: when it becomes true the phase stops after the current one.
  const std::atomic<bool>* interrupt = nullptr;
  // Whether `interrupt` is set now.
  bool interrupt_requested() const { return interrupt != nullptr && interrupt->load(std::memory_order_relaxed); }
  // Aggregation stops as soon as a cluster has this many particles (0: never).
  std::uint32_t stop_at_cluster_size = 0;
  // Validation mode: run validate() every this many events (0: never). O(N) each time.
  std::uint64_t validate_every = 0;
  // Called every few thousand events; the caller decides whether to print.
  std::function<void(const Progress&)> progress;
  // Called every few thousand events between two events, when the state is whole (save()
  // may be called from it): periodic checkpoints.
  std::function<void()> between_events;
  // Time-series sampling: samples_per_decade log-spaced samples from first_sample_time.
  double first_sample_time = 1e-2;
  int samples_per_decade = 10;
  // Snapshots during aggregation, handed to `snapshot` (nothing is taken without it). For
  // each value of snapshot_clusters (any order; a value >= N means the start of aggregation),
  // once, right after the merge that makes the number of clusters <= value; for each value of
  // snapshot_times, once, at that time (after every event at or before it). A limit that
  // stops the run first leaves the later ones out. The engine compares the state with the
  // next value of each list once per event; the run itself is the same with or without.
  std::vector<std::uint32_t> snapshot_clusters;
  std::vector<double> snapshot_times;
  std::function<void(const Snapshot&)> snapshot;
  // Near lists (the nearly resting pairs of large clusters) for pairs of clusters both at
  // least this large (0: none), listing the particle pairs within near_list_skin diameters of
  // each other. The run is the same bit for bit whatever the values (tested); only the work
  // it takes changes. In validation mode every use of a list is checked against the tree
  // search it replaces.
  std::uint32_t near_list_size = 32;
  double near_list_skin = 0.5;
};

// The limits of the options that size work: sampling (a run takes about
// samples_per_decade samples for each decade of time it spans) and near lists (every particle
// pair within the skin is listed).
inline constexpr int kMaxSamplesPerDecade = 1000;
inline constexpr double kMaxNearListSkin = 2.0;
// Throws std::invalid_argument for options the engine cannot run: first_sample_time not
// finite and positive (the sampling never advanced, and the time series grew without end),
// samples_per_decade outside 1 ... kMaxSamplesPerDecade, near_list_skin outside 0 ...
// kMaxNearListSkin (or NaN), or a NaN snapshot time. Simulation and ElasticGas check theirs.
void require_supported(const SimulationOptions& options);

class Simulation {
 public:
  // The state is taken by value (move it in): it is freed before the initial prediction.
  // Throws std::invalid_argument for a state or options that require_supported() refuses.
  // The state must not overlap (make_lattice and read_initial_csv see to it; validate()
  // reports an overlap): the constructor does not search for one, an O(N) pass with its own
  // memory at the start of a run, where the dense runs' memory peaks.
  Simulation(ParticleState initial, CollisionRule rule, SimulationOptions options = {});
  ~Simulation();
  Simulation(const Simulation&) = delete;
  Simulation& operator=(const Simulation&) = delete;

  // Elastic phase: runs until every particle has collided at least `collisions` times.
  StopReason thermalize(std::uint32_t collisions);
  // Sticking phase: runs until one cluster is left. Time series and merges are recorded.
  StopReason aggregate();

  double time() const;
  std::size_t particle_count() const;
  std::size_t cluster_count() const;
  // Positions wrapped into [0, L) and velocities at the current time.
  ParticleState state() const;
  // Cluster id of each particle: a merged cluster keeps the id of the larger of the two
  // (the lower id when sizes are equal); a single particle's cluster id is its own id.
  std::vector<std::uint32_t> cluster_ids() const;
  const std::vector<MergeRecord>& merges() const;
  const std::vector<TimeSample>& time_series() const;
  // Snapshot values (SimulationOptions::snapshot_*, each distinct value once) not reached yet.
  std::size_t snapshots_left() const;
  const SimulationCounters& counters() const;
  // Wall time spent in parallel prediction (initial prediction and large re-predictions).
  double parallel_seconds() const;
  double kinetic_energy() const;
  Vec2 momentum() const;
  // Hex digest of positions, velocities, cluster ids and time.
  std::string state_hash() const;
  // The id of a cluster with the most particles (the lowest such id).
  std::uint32_t largest_cluster() const;
  std::uint32_t cluster_size(std::uint32_t cluster) const;
  // Re-predicts one cluster from the current time, as after an event that changed it (its
  // earlier events become stale). For benchmarks of the predictor; the run is unaffected.
  void repredict_cluster(std::uint32_t cluster);
  // Checks every internal invariant; throws std::logic_error naming the first breach.
  void validate() const;
  // Frees what only further events need (the event queue and the broad phase, about half of
  // the engine), so that the final state and the observables fit in that memory. The state,
  // its readers and state_hash() stay; thermalize(), aggregate(), save(), validate() and
  // repredict_cluster() throw std::logic_error afterwards.
  void release_predictions();

  // The whole state, from which load() continues exactly as this run would have: the same
  // events, the same bytes. Taken between events (after a phase stopped).
  std::string save() const;
  // The same bytes, into `out` (a checkpoint file written as they come, checkpoint.hpp).
  void save(ArchiveWriter& out) const;
  // Throws ArchiveError (archive.hpp) for bytes that are not a state saved by save() as far
  // as the checks reach: the format, sizes and every index the run follows, the trees' links
  // and heights, each cluster's members and leaves, the speeds and the sampling state. Bytes
  // that pass may still hold a state no run makes (a damaged position, say), which runs
  // without a crash or a hang but not as the saved run would; a checkpoint file's checksum
  // (checkpoint.hpp) is what proves bytes unchanged.
  // Run-time options (progress, interrupt, limits, validation) come from `options`;
  // log_merges and the sampling grid come from the saved state.
  static std::unique_ptr<Simulation> load(std::string_view bytes, SimulationOptions options);
  // The same from a reader (a checkpoint's state read straight from its file), to its end.
  static std::unique_ptr<Simulation> load(ArchiveReader& in, SimulationOptions options);

  struct Engine;

 private:
  Simulation() = default;
  std::unique_ptr<Engine> engine_;
};

}  // namespace fractal
