// The elastic phase (thermalization) as a plain hard-disk event-driven gas: every cluster is
// a single particle there, so the cluster machinery (trees, windows, refresh events) is
// replaced by a cell list with cell-crossing events and one event per particle
// (ParticleEventCalendar). Invariant: each particle's event is the earlier of its next cell
// crossing (in a dilute gas, only one that comes before the next sweep of the cells, which
// lists in its cell every disk that would otherwise run past its margin first) and the first
// contact with any particle it has seen since its last collision (the best one kept, checked
// by collision counters when it comes due), which makes the sequence of collisions exactly
// that of an all-pairs search.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "fractal/particle_state.hpp"
#include "fractal/simulation.hpp"

namespace fractal {

class ElasticGas {
 public:
  // Boxes with fewer than five cells of side > 1 per axis (L < ~5) run on the general
  // engine (Simulation with the elastic rule); everything else on the cell list.
  // options.log_merges logs every collision (time and the two particles) for tests.
  // The state is taken by value (move it in); the cell-list gas frees it before its first
  // prediction.
  // Throws std::invalid_argument for a state or options that require_supported() refuses;
  // the state must not overlap (as for Simulation).
  ElasticGas(ParticleState initial, SimulationOptions options = {});
  ~ElasticGas();
  ElasticGas(const ElasticGas&) = delete;
  ElasticGas& operator=(const ElasticGas&) = delete;

  // Runs until every particle has collided at least `collisions` times.
  StopReason thermalize(std::uint32_t collisions);

  double time() const;
  std::size_t particle_count() const;
  // Positions wrapped into [0, L) and velocities at the current time.
  ParticleState state() const;
  // The same state, made after freeing everything else the gas holds (the event list and
  // the cells: a dense gas's largest parts), so that state and gas are never both whole.
  // The gas is spent afterwards: thermalize(), validate(), save() and take_state() then
  // throw std::logic_error.
  ParticleState take_state();
  const SimulationCounters& counters() const;  // refreshes count cell crossings (a sweep's steps included)
  double parallel_seconds() const;
  double kinetic_energy() const;
  // Collisions so far (time, lower particle, higher particle), when options.log_merges.
  const std::vector<MergeRecord>& collisions() const;
  // How the strips ran (SimulationOptions::gas_strips): rounds, rounds in which some strip
  // ran past the cut and was undone back to it, the events the rounds kept (the rest ran
  // serially) and those they undid. One strip: no rounds.
  struct StripRuns {
    std::uint32_t strips = 1;
    std::uint64_t rounds = 0;
    std::uint64_t undone_rounds = 0;
    std::uint64_t round_events = 0;
    std::uint64_t undone_events = 0;  // events run in rounds and undone (run again later)
  };
  StripRuns strip_runs() const;
  // Cell crossings since the last collision (over thermalize() calls, and saved), as the
  // stall and motion checks count them (the cell list only; 0 on the general engine).
  std::uint64_t crossings_since_collision() const;
  // How many candidates the cell list's filter tests at once: 8 (AVX-512, dilute gases), 4
  // (AVX), 2, or 0 where the general engine runs the gas. The same run either way; only its
  // speed differs.
  std::uint32_t filter_lanes() const;
  // True when the cell list runs this gas (false: the general engine does).
  bool uses_cell_list() const;
  void validate() const;

  // The whole state; load() continues exactly as this gas would have. load() throws
  // ArchiveError for bytes that are not such a state as far as its checks reach (as
  // Simulation::load(): sizes, indices, the particles' paths and speeds); a checkpoint file's
  // checksum is what proves bytes unchanged.
  std::string save() const;
  // The same bytes, into `out` (checkpoint.hpp).
  void save(ArchiveWriter& out) const;
  static std::unique_ptr<ElasticGas> load(std::string_view bytes, SimulationOptions options);
  // The same from a reader (a checkpoint's state read straight from its file), to its end.
  static std::unique_ptr<ElasticGas> load(ArchiveReader& in, SimulationOptions options);

  struct CellGas;

 private:
  ElasticGas() = default;
  void require_whole(const char* what) const;
  bool spent_ = false;
  std::unique_ptr<CellGas> cells_;
  std::unique_ptr<Simulation> general_;
};

}  // namespace fractal
