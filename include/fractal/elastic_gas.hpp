// The elastic phase (thermalization) as a plain hard-disk event-driven gas: every cluster is
// a single particle there, so the cluster machinery (trees, windows, refresh events) is
// replaced by a cell list with cell-crossing events and one event per particle
// (ParticleEventCalendar). Invariant: each particle's event is the earlier of its next cell
// crossing and the first contact with any particle it has seen since its last collision
// (the best one kept, checked by collision counters when it comes due), which makes the
// sequence of collisions exactly that of an all-pairs search.
//
// Parallel: the box is cut into strips of whole rows of cells, one per thread of the task
// pool (options.gas_strips overrides; each strip at least 18 rows), and every strip runs its
// own particles' events on its own calendar. An event touches only cells and particles
// within three rows of its particle's row: its own and its partner's cells and their
// neighbours, and its best contact's partner, which (straight paths since that contact was
// found) stays within two rows of it, |dy| being linear in time. The one field read from a
// particle that may have gone far (its collision count, to see whether it has collided)
// is atomic, and only whether it changed matters. So two events of different strips can
// touch the same data only when both lie within kStripMargin (8) rows of the other strip;
// such an event runs only once it comes before (under ParticleEvent's order) everything the
// other strip has still to run: its published progress and its mail (particles handed over
// across the edge, and partners' new events). Every two events that touch the same data
// thus run in the order of one event list, and the run is bit-for-bit that of one strip,
// for any number of strips or threads (tests/elastic_gas_test: StripsRunTheSameGas...).
//
// Windows: the gas runs in windows of time (each sized for about one event per particle
// from the last one's count) and stops only at a window's end: thermalize(K) runs to the
// end of the window in which the last particle reached K collisions. With one strip, a
// limit (max_events, interrupt) may also stop it between two events; a run with a finite
// max_events always uses one strip, so that it stops at exactly that event.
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
  ElasticGas(ParticleState initial, SimulationOptions options = {});
  ~ElasticGas();
  ElasticGas(const ElasticGas&) = delete;
  ElasticGas& operator=(const ElasticGas&) = delete;

  // Runs until every particle has collided at least `collisions` times (to the end of that
  // window).
  StopReason thermalize(std::uint32_t collisions);

  double time() const;
  std::size_t particle_count() const;
  // Positions wrapped into [0, L) and velocities at the current time.
  ParticleState state() const;
  const SimulationCounters& counters() const;  // refreshes count cell crossings
  // Wall time of the work that the task pool shares with two or more threads (the windows
  // and the first prediction of a gas that fits two strips), also when run on one.
  double parallel_seconds() const;
  double kinetic_energy() const;
  // Collisions so far (time, lower particle, higher particle), when options.log_merges.
  const std::vector<MergeRecord>& collisions() const;
  // True when the cell list runs this gas (false: the general engine does).
  bool uses_cell_list() const;
  void validate() const;

  // The whole state; load() continues exactly as this gas would have.
  std::string save() const;
  static std::unique_ptr<ElasticGas> load(std::string_view bytes, SimulationOptions options);

  struct CellGas;

 private:
  ElasticGas() = default;
  std::unique_ptr<CellGas> cells_;
  std::unique_ptr<Simulation> general_;
};

}  // namespace fractal
