// The hard-disk gas of the elastic phase. Why it is exact: for every two particles in
// neighbouring cells, their contact time in that image (the one where their cells are
// neighbours) is no earlier than the best contact one of them holds (its own event comes no
// later than that); validate() checks it, and contact() says why predictions may take the
// nearest image instead. A collision re-predicts both particles
// over their whole 3x3 neighbourhood; a crossing predicts the crossing particle against the
// row or column of cells it newly neighbours, on top of its best contact, stale or not; a
// best contact found stale (its partner has collided since) when it comes due is
// re-predicted over the whole neighbourhood. A stale best contact still bounds the contacts
// with the particles it was chosen among that have not collided since (it was the first of
// them), and those that have collided predicted their new paths themselves, so it may wait
// until its time to be re-predicted. For the same reason the dilute gas's best contacts keep
// their runner-up (the first of the other contacts found, or none), and one found stale
// becomes its runner-up instead of a prediction (in 0.17 of a collision's 0.19): it bounds
// the same contacts less the stale partner's (see BestContactOf).
// A disk's cell is the one it is listed in. It may run up to a margin past that cell's sides
// (its crossing, an event, lists it in the next cell there), and in a dilute gas a sweep
// every so often lists every disk that would otherwise run past its margin before the next
// sweep in the cell it lies in, one step at a time, each step a crossing's work done without
// an event of its own (see sweep()). Disks in cells that are not neighbours are more than a
// cell side less two margins (> 1) apart.
#include "fractal/elastic_gas.hpp"

#include <tbb/global_control.h>
#include <tbb/task_arena.h>
#include <tbb/task_group.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cstddef>
#include <cmath>
#include <cstdio>
#include <exception>
#include <iterator>
#include <mutex>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <thread>
#include <type_traits>

#include "fractal/archive.hpp"
#include "fractal/contact_filter.hpp"
#include "fractal/contact_time.hpp"
#include "fractal/floor.hpp"
#include "fractal/index_sort.hpp"
#include "fractal/particle_event_calendar.hpp"
#include "fractal/release_pages.hpp"
#include "fractal/vec.hpp"

namespace fractal {

namespace {

using Entry = ParticleEvent;
constexpr std::uint32_t kNone = ParticleEvent::kNoPartner;
// A best contact's runner-up that is not known (see BestContactOf).
constexpr std::uint32_t kUnknown = kNone - 1;

// One turn of a spin wait (the rounds' threads wait for each other a few microseconds);
// after a thousand turns it yields, so that a machine with more runnable threads than cores
// (parallel test jobs) does not lose whole time slices to a waiting thread.
inline void spin_pause(std::uint32_t& turns) {
  if (++turns > 1024) {
    std::this_thread::yield();
    return;
  }
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#else
  std::this_thread::yield();
#endif
}

// The minimum image of a neighbour is its neighbouring-cell image only when two cells are
// less than half the box: at least five cells per axis.
constexpr std::int64_t kMinCellsPerAxis = 5;
// Cells a little wider than a diameter, so that a position off by round-off near a cell
// boundary never hides a contact.
constexpr double kMinCellSide = 1.0 + 1e-6;
// Cell side in mean particle spacings L/sqrt(N). Larger cells mean fewer crossings and more
// candidates per query; measured at N = 10^5 (bench/RESULTS.md, "elastic gas cell size").
constexpr double kCellSpacings = 1.5;
// From this packing fraction on, cells of one spacing that hold two paths inline: where
// collisions make a large share of the events, a prediction's candidates cost more than the
// crossings that smaller cells add (per collision at N = 2*10^5: -17 % at nu = 0.15 and 0.3,
// -45 % at 0.78, no change at 0.078; bench/RESULTS.md, "Crowded gases in cells of one spacing").
constexpr double kDenseFraction = 0.15;
constexpr double kDenseCellSpacings = 1.0;

// A disk stays listed in its cell until it has run kMarginShare of the spare width (a cell
// side less a diameter, halved) past the cell's side. Disks listed in cells that are not
// neighbours are then still more than a diameter apart (a cell side less two margins:
// (1 - kMarginShare) of a side plus kMarginShare of kMinCellSide). The dilute gas's crossings
// come in sweeps (see sweep()): a sweep lists a disk in the cell it lies in where it finds
// that it would run past its margin before the next one; sweeps come every kSweepShare of
// that margin run at the gas's rms speed. A margin of 0.97 against 0.9: collisions a second
// of N = 10^6, nu = 0.0078 one-strip segments about 10 % higher, the medians of seven
// alternating runs (bench/RESULTS.md). The crowded gas (two slots) has no sweeps, and its
// margin (0.30 at nu = 0.3, cells of 1.62) spares the crossings of disks that turn back near
// a side: 0.83 -> 0.38 a collision at nu = 0.3, N = 2*10^5 (bench/RESULTS.md).
constexpr double kMarginShare = 0.97;
constexpr double kSweepShare = 0.75;

// Cells per side of a tile of the cell array (see cell_index).
constexpr std::uint32_t kTile = 4;
// Tiles a sweep scans ahead of those whose disks it steps, the disks fetched meanwhile (one:
// a tile whose disks mostly do not step took too little time, and a sweep waited for a
// third of its disks; see sweep()).
constexpr std::uint32_t kSweepLag = 2;

constexpr std::uint64_t kProgressEvery = 4096;
constexpr std::uint32_t kPredictedReportEvery = 65536;  // disks, in predict_all()
constexpr std::uint64_t kMotionCheckEvery = 65536;
constexpr std::uint64_t kStallEventsBase = 1'000'000;
constexpr std::uint64_t kStallEventsPerParticle = 1000;
// Nor may time stop: disks in contact everywhere (a square lattice at nu = pi/4) collide at
// one time without end. This many events in a row at one time end the run as stalled.
constexpr std::uint64_t kSameTimeEventsBase = 100'000;
constexpr std::uint64_t kSameTimeEventsPerParticle = 100;
// "GAS2": SimulationCounters (saved whole) gained dropped_stale_events.
// "GAS3": the cells depend on the packing fraction (two-slot cells of one spacing from
// kDenseFraction on), a "GAS2" state's disks name cells of the old layout; and
// SimulationCounters gained near_lists_built and near_list_pairs.
// "GAS4": the stall checks' counts (since_contact, same_time) are saved.
// "GAS5": dilute gases list disks in cells with a margin and sweeps (sweep_every, next_sweep
// saved); a "GAS4" state's events were made without them.
// "GAS6": the five-slot cells' best contacts keep their runner-ups (32 bytes each).
// "GAS7": the two-slot cells' disks run a margin past their cells too (a "GAS6" crowded
// gas's bests and crossings were made without it).
// "GAS8": whether the first prediction was interrupted (first_prediction_pending, last).
constexpr std::uint32_t kFormat = 0x47415338;
constexpr std::uint8_t kCellListTag = 1, kGeneralTag = 2;

// One particle, 64 bytes (one cache line): its straight path since its last collision and
// its place in the cell list. ix, iy count cells along the path from the anchor's own frame
// (they run past the box edges; the cell index wraps them).
struct alignas(64) Disk {
  Vec2 anchor;          // position at anchor_time, wrapped into [0, L)
  Vec2 velocity;
  double anchor_time;
  std::int32_t ix, iy;
  std::uint32_t cell;
  std::uint32_t next;           // next particle of its cell's overflow list, kNone at the end
  std::uint32_t collisions;
  std::uint32_t last_partner;   // the particle of its last collision, kNone before any
};
static_assert(sizeof(Disk) == 64);

// A particle's path as its cell holds it: what the predictions of its neighbours read, its
// collision count included (what a best contact records of its partner), so that a
// prediction reads no candidate's disk.
struct Path {
  Vec2 anchor = Vec2::Zero();
  Vec2 velocity = Vec2::Zero();
  double anchor_time = 0.0;
  std::uint32_t particle = 0;
  std::uint32_t collisions = 0;
};
static_assert(sizeof(Path) == 48);

// A cell holds the paths of its first Slots particles in one block, so that a prediction
// reads a neighbour cell and its candidates in one DRAM access instead of a cell head and
// then each candidate (at N = 10^6 a dependent access costs about 300 ns). Cells of 1.5
// spacings hold 2.25 particles on average in five slots (256 bytes); further ones (a few %
// of cells in a dilute gas) are listed through Disk::next and read from the disks. From
// kDenseFraction on, cells of one spacing hold about one, in two slots (128 bytes; 0.1 % of
// the particles of an N = 10^6, nu = 0.78 gas lie beyond them). Slot copies are rewritten whenever a
// path changes (collide). The slots lie field by field (an array of each of a path's parts), so
// that the candidate filter loads two or four slots' x, y, ... in one instruction each.
template <std::uint32_t Slots>
struct alignas(64) CellOf {
  double anchor_x[Slots] = {}, anchor_y[Slots] = {};
  double velocity_x[Slots] = {}, velocity_y[Slots] = {};
  double anchor_time[Slots] = {};
  std::uint32_t particle[Slots] = {}, collisions[Slots] = {};
  std::uint32_t count = 0;     // slots in use
  std::uint32_t overflow = kNone;  // first particle beyond the slots

  Path slot(std::uint32_t s) const {
    return {Vec2(anchor_x[s], anchor_y[s]), Vec2(velocity_x[s], velocity_y[s]), anchor_time[s], particle[s], collisions[s]};
  }
  void set_slot(std::uint32_t s, const Path& p) {
    anchor_x[s] = p.anchor.x();
    anchor_y[s] = p.anchor.y();
    velocity_x[s] = p.velocity.x();
    velocity_y[s] = p.velocity.y();
    anchor_time[s] = p.anchor_time;
    particle[s] = p.particle;
    collisions[s] = p.collisions;
  }
};
static_assert(sizeof(CellOf<5>) == 256);
static_assert(sizeof(CellOf<2>) == 128);

// A contact a particle has found: its time, partner and the partner's collision count then.
struct Contact {
  double time = kNever;
  std::uint32_t partner = kNone;
  std::uint32_t partner_collisions = 0;
};
struct NoContact {};

// The first contact a particle has found since its last collision (partner kNone: none).
// kRunnerUp (the dilute gas's five-slot cells): also the first after it, its runner-up, what
// a best contact found stale becomes without a prediction (see the top of this file). The
// runner-up is the first of the contacts found other than the best (partner kNone: there are
// none), unless it was promoted itself: then it is not known (kUnknown) until a contact is
// found before the best, and a best contact found stale is predicted anew. (Not in the crowded
// gas's two-slot cells: the 16 bytes a particle more would put the nu = 0.78 run past 300 MB.)
// Aligned to its size, so that no best contact straddles two cache lines (32 bytes at
// malloc's 16-byte alignment: one in two did, and N = 10^6 dilute segments ran 8 % slower).
template <bool kRunnerUp>
struct alignas(kRunnerUp ? 32 : 16) BestContactOf {
  double time = kNever;
  std::uint32_t partner = kNone;
  std::uint32_t partner_collisions = 0;  // the partner's collision count when it was found
  [[no_unique_address]] std::conditional_t<kRunnerUp, Contact, NoContact> next;

  // A contact found for particle i with partner p (its collision count `collisions`) at time t.
  [[gnu::always_inline]] void offer(std::uint32_t i, double t, std::uint32_t p, std::uint32_t collisions) {
    const Entry found{t, i, p};
    if (found.before(Entry{time, i, partner})) {
      if constexpr (kRunnerUp) next = {time, partner, partner_collisions};
      time = t;
      partner = p;
      partner_collisions = collisions;
    } else if constexpr (kRunnerUp) {
      if (next.partner != kUnknown && found.before(Entry{next.time, i, next.partner})) next = {t, p, collisions};
    }
  }
  // The runner-up made the best contact (the best was found stale); false where it is not
  // known (or not kept).
  bool promote() {
    if constexpr (kRunnerUp) {
      if (next.partner == kUnknown) return false;
      time = next.time;
      partner = next.partner;
      partner_collisions = next.partner_collisions;
      next = {kNever, partner == kNone ? kNone : kUnknown, 0};
      return true;
    } else {
      return false;
    }
  }
  // Whether the runner-up is one the offers and promotions can make.
  bool consistent(std::size_t particles) const {
    if constexpr (kRunnerUp) {
      if (next.partner == kUnknown) return next.time == kNever && partner != kNone;
      if (next.partner == kNone) return next.time == kNever;
      return next.partner < particles && partner != kNone && !Entry{next.time, 0, next.partner}.before(Entry{time, 0, partner});
    } else {
      return true;
    }
  }
};
static_assert(sizeof(BestContactOf<true>) == 32 && sizeof(BestContactOf<false>) == 16);

// Whether unit-diameter disks cover at least `fraction` of a box.
bool packed_to(double fraction, double box, std::size_t particles) {
  return static_cast<double>(particles) * std::numbers::pi / 4.0 >= fraction * box * box;
}
bool is_dense(double box, std::size_t particles) { return packed_to(kDenseFraction, box, particles); }

std::int64_t cells_per_axis_for(double box, std::size_t particles) {
  if (particles < 2 || !(box > 0.0)) return 0;
  const double spacing = box / std::sqrt(static_cast<double>(particles));
  const double side = std::max(kMinCellSide, (is_dense(box, particles) ? kDenseCellSpacings : kCellSpacings) * spacing);
  // Few particles in a big box: still five cells, when they are wide enough.
  const double cells = std::max(std::floor(box / side), std::min(5.0, std::floor(box / kMinCellSide)));
  return cells >= static_cast<double>(kMinCellsPerAxis) ? static_cast<std::int64_t>(cells) : 0;
}

}  // namespace

// The cell-list gas as the public face uses it; CellGasOf<Slots> is the gas.
struct ElasticGas::CellGas {
  virtual ~CellGas() = default;
  virtual void predict_all() = 0;
  virtual StopReason thermalize(std::uint32_t collisions) = 0;
  virtual double time() const = 0;
  virtual std::uint32_t particle_count() const = 0;
  virtual ParticleState state() const = 0;
  // Frees the event list, the cells and the best contacts; only state() is left.
  virtual void release_predictions() = 0;
  virtual const SimulationCounters& counters_so_far() const = 0;
  virtual double kinetic_energy() const = 0;
  virtual const std::vector<MergeRecord>& collision_log() const = 0;
  virtual void validate() const = 0;
  virtual void save(ArchiveWriter& out) const = 0;
  virtual ElasticGas::StripRuns strip_runs() const = 0;
  virtual std::uint64_t crossings_since_collision() const = 0;
  virtual std::uint32_t filter_lanes() const = 0;
};

namespace {

// The counters an event of the gas changes, as a lane saves them before each event it runs.
struct GasCounts {
  std::uint64_t events, stale_events, elastic_collisions, refreshes, predictions, candidate_pairs, node_pairs;
};
GasCounts gas_counts(const SimulationCounters& c) {
  return {c.events, c.stale_events, c.elastic_collisions, c.refreshes, c.predictions, c.candidate_pairs, c.node_pairs};
}
void set_gas_counts(SimulationCounters& c, const GasCounts& g) {
  c.events = g.events;
  c.stale_events = g.stale_events;
  c.elastic_collisions = g.elastic_collisions;
  c.refreshes = g.refreshes;
  c.predictions = g.predictions;
  c.candidate_pairs = g.candidate_pairs;
  c.node_pairs = g.node_pairs;
}
void add_gas_counts(SimulationCounters& to, const SimulationCounters& c) {
  to.events += c.events;
  to.stale_events += c.stale_events;
  to.elastic_collisions += c.elastic_collisions;
  to.refreshes += c.refreshes;
  to.predictions += c.predictions;
  to.candidate_pairs += c.candidate_pairs;
  to.node_pairs += c.node_pairs;
}

enum class EventKind : std::uint8_t { crossing, stale, collision };

// Threads the strips may use: the task arena's, within the global limit (`--threads` sets
// the limit, not the arena, and the arena alone reported the hardware's threads).
int strip_threads() {
  const std::size_t limit = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
  return static_cast<int>(std::min<std::size_t>(static_cast<std::size_t>(tbb::this_task_arena::max_concurrency()), limit));
}

// Strips: rows of cells a strip has at least (its events run in parallel but in its top row
// and where they leave its rows), and the events a strip runs in one round at most. The
// default (one strip per thread) asks for more rows a strip: a round ends at the first event
// any strip leaves to the serial loop, and with fewer rows a round is too short to pay for
// its barrier (N = 10^4 with 33 rows a strip: the gas 35-60 % slower on two threads than
// serial; at 57 rows from a 15 % gain to a 40 % loss as the VM's minutes went; at 88 and more
// a wash or a gain; bench/RESULTS.md, "Strips by default from 64 rows", measured while both
// rows at an edge were frozen).
constexpr std::int64_t kMinStripRows = 8;
constexpr std::int64_t kDefaultStripRows = 64;
constexpr std::uint32_t kMaxStrips = 64;
constexpr std::size_t kRoundEvents = 2048;
// Rows of a strip (see choose_strips): its top row; its bottom row; the row below the top
// one; the others.
constexpr std::uint8_t kTopRow = 0, kBottomRow = 1, kNearTop = 2, kDeepRow = 3;

template <std::uint32_t kSlots>
struct CellGasOf final : ElasticGas::CellGas {
  using Cell = CellOf<kSlots>;
  using BestContact = BestContactOf<(kSlots > 2)>;

  // --- lanes ---------------------------------------------------------------------------
  // A lane runs events: the serial loop's one, or a strip's in a round (speculative: it
  // saves everything an event overwrites, so that the round can be cut back to any event).

  // One event a strip ran in a round: its key, and what the lane had logged before it.
  struct Record {
    Entry key;
    GasCounts before;
    std::uint32_t disks, best, cells, log;  // sizes of the undo lists and the collision log
    EventKind kind;
    std::uint8_t reached;  // particles that reached the collision target in it
  };
  // A cell as a lane saved it: its count, overflow and the particles in its slots. Their
  // paths are not saved: between events a slot holds exactly its particle's path (what
  // validate() checks), so the restored disks give them again.
  struct SavedCell {
    std::uint32_t cell, count, overflow;
    std::uint32_t particle[kSlots];
  };
  // Aligned to a cache line: the lanes lie side by side in a vector, each written by its own
  // thread at every event, and must not share a line.
  struct alignas(64) Lane {
    double now = 0.0;
    SimulationCounters* counters = nullptr;
    std::vector<MergeRecord>* log = nullptr;
    std::uint32_t strip = 0;
    bool speculative = false;
    std::uint32_t reached = 0;
    std::uint64_t round_reached = 0;  // particles that reached the target in the round's events kept so far
    SimulationCounters own_counters;
    std::vector<MergeRecord> own_log;
    std::vector<std::pair<std::uint32_t, Disk>> undo_disks;
    std::vector<std::pair<std::uint32_t, BestContact>> undo_best;
    std::vector<SavedCell> undo_cells;
    std::vector<Record> records;
    Entry head{kNever, kNone, kNone};  // the event it stopped at
  };

  CellGasOf(const ParticleState& initial, SimulationOptions opts, std::int64_t cells_per_axis)
      : options(std::move(opts)),
        box(initial.box_size),
        half_box(0.5 * initial.box_size),
        four_lanes(options.filter_lanes >= 4 && four_lanes_available()),
        eight_lanes(options.filter_lanes >= 8 && four_lanes && kSlots >= 4 && eight_lanes_available()),
        n(static_cast<std::uint32_t>(initial.size())),
        m(cells_per_axis),
        tiles((cells_per_axis + kTile - 1) / kTile),
        cell_side(box / static_cast<double>(cells_per_axis)),
        per_cell_side(1.0 / cell_side),
        disks(n),
        cells(static_cast<std::size_t>(tiles * tiles * kTile * kTile)),
        best(n, BestContact{}),
        id_of(n) {
    serial.counters = &counters;
    serial.log = &log;
    margin = std::max(0.0, kMarginShare * (0.5 * (cell_side - kMinCellSide)));
    tabulate_parts();
    choose_strips();
    // Particles are stored cell by cell (row-major over cells, input order within a cell),
    // so that neighbours start out near each other in memory (a counting sort by cell).
    {
      std::vector<std::uint32_t> cell_of(n), start(static_cast<std::size_t>(m * m) + 1, 0);
      for (std::uint32_t p = 0; p < n; ++p) {
        const Vec2 x = wrap(initial.position[p], box);
        cell_of[p] = static_cast<std::uint32_t>(cell_coordinate(x.y()) * m + cell_coordinate(x.x()));
        ++start[cell_of[p] + 1];
      }
      for (std::size_t c = 0; c + 1 < start.size(); ++c) start[c + 1] += start[c];
      for (std::uint32_t p = 0; p < n; ++p) id_of[start[cell_of[p]]++] = p;
    }
    for (std::uint32_t k = 0; k < n; ++k) {
      const std::uint32_t p = id_of[k];
      Disk& d = disks[k];
      d.anchor = wrap(initial.position[p], box);
      d.velocity = initial.velocity[p];
      d.anchor_time = 0.0;
      d.collisions = 0;
      d.last_partner = kNone;
      place_in_cell(k);
      link(serial, k);
    }
  }

  // Strips of whole rows: as many as asked, each at least kMinStripRows; by default one per
  // thread, each at least kDefaultStripRows.
  void choose_strips() {
    const bool asked = options.gas_strips != 0;
    std::int64_t wanted = asked ? options.gas_strips : strip_threads();
    wanted = std::clamp<std::int64_t>(std::min<std::int64_t>(wanted, m / (asked ? kMinStripRows : kDefaultStripRows)), 1,
                                      kMaxStrips);
    strips = static_cast<std::uint32_t>(wanted);
    queues.resize(strips);
    if (strips == 1) return;
    lanes.resize(strips);
    strip_of_row.resize(static_cast<std::size_t>(m));
    row_kind.resize(static_cast<std::size_t>(m));
    for (std::uint32_t s = 0; s < strips; ++s) {
      const std::int64_t lo = m * s / strips, hi = m * (s + 1) / strips;
      for (std::int64_t r = lo; r < hi; ++r) {
        strip_of_row[r] = static_cast<std::uint8_t>(s);
        // An event of a particle in row r reads rows r - 1 .. r + 1 and writes row r, and one
        // row more towards where it goes when it crosses into the next row (it reads the row
        // beyond and writes the row it enters) or when its collision's anchor lands in the
        // next row by round-off. Of the two rows that face each other across an edge
        // between strips, the lower strip's top row is frozen in a round (none of its
        // events runs there, and none runs that writes it: the row below crosses into it
        // only serially), so the upper strip's bottom row runs its events, which read the
        // frozen row and write their own, which nothing else reads in the round. Of the
        // bottom row's events only a crossing down out of the strip, a collision that moves
        // an anchor out of the strip and an event with another strip's particle are left to
        // the serial loop (interior(); an anchor that lands in the next row into the strip
        // stays in the strip). (Until the eighteenth session both facing rows were
        // frozen, and the rows next to them half: rounds ended about 1.6 times as often.)
        row_kind[r] = r + 1 == hi ? kTopRow : r == lo ? kBottomRow : r + 2 == hi ? kNearTop : kDeepRow;
      }
      lanes[s].strip = s;
      lanes[s].speculative = true;
      lanes[s].counters = &lanes[s].own_counters;
      lanes[s].log = &lanes[s].own_log;
    }
    holder.resize(n);
  }

  // --- cells ---------------------------------------------------------------------------

  std::int32_t cell_coordinate(double x) const {
    const auto c = static_cast<std::int64_t>(floor_of(x * per_cell_side));
    return static_cast<std::int32_t>(std::clamp<std::int64_t>(c, 0, m - 1));
  }
  // Most coordinates are already in [0, m): the division (tens of cycles, several per
  // prediction) only for the few that ran past a box edge.
  std::uint32_t wrapped(std::int64_t c) const {
    if (c >= 0 && c < m) return static_cast<std::uint32_t>(c);
    return static_cast<std::uint32_t>(((c % m) + m) % m);
  }
  // Cells are stored in square tiles of kTile x kTile (a 4 KB page of five-slot cells), tile
  // rows one after another, so that a neighbourhood or a crossing reads one or two pages
  // instead of three rows of cells m cells apart. The index is a column part plus a row part.
  // (No layout can hide a contact: cells that shared a slot would only list more candidates.)
  std::uint32_t column_part(std::uint32_t wx) const { return (wx / kTile) * kTile * kTile + wx % kTile; }
  std::uint32_t row_part(std::uint32_t wy) const {
    return (wy / kTile) * static_cast<std::uint32_t>(tiles) * kTile * kTile + (wy % kTile) * kTile;
  }
  // The parts for coordinates from -kPartPad to m - 1 + kPartPad (a path's cell coordinates
  // run a few cells past the box edges before its next collision re-anchors it), looked up:
  // one load each instead of a wrap and the tile arithmetic, a dozen times an event.
  static constexpr std::int64_t kPartPad = 8;
  void tabulate_parts() {
    column_parts.resize(static_cast<std::size_t>(m + 2 * kPartPad));
    row_parts.resize(column_parts.size());
    part_count = column_parts.size();
    for (std::int64_t c = -kPartPad; c < m + kPartPad; ++c) {
      column_parts[static_cast<std::size_t>(c + kPartPad)] = column_part(wrapped(c));
      row_parts[static_cast<std::size_t>(c + kPartPad)] = row_part(wrapped(c));
    }
  }
  template <class Part>
  [[gnu::always_inline]] inline std::uint32_t part_of(const std::vector<std::uint32_t>& parts, std::int64_t c, Part part) const {
    const auto k = static_cast<std::uint64_t>(c + kPartPad);
    return k < part_count ? parts[k] : part(wrapped(c));
  }
  [[gnu::always_inline]] inline std::uint32_t column_of(std::int64_t cx) const {
    return part_of(column_parts, cx, [this](std::uint32_t w) { return column_part(w); });
  }
  [[gnu::always_inline]] inline std::uint32_t row_of(std::int64_t cy) const {
    return part_of(row_parts, cy, [this](std::uint32_t w) { return row_part(w); });
  }
  [[gnu::always_inline]] inline std::uint32_t cell_index(std::int64_t cx, std::int64_t cy) const { return row_of(cy) + column_of(cx); }
  // The 3x3 cells around a particle's cell, row by row (three columns and three rows
  // wrapped, not nine cells).
  void neighbourhood_of(const Disk& d, std::uint32_t (&near)[9]) const { neighbourhood_at(d.ix, d.iy, near); }
  // The same around cell (cx, cy).
  [[gnu::always_inline]] inline void neighbourhood_at(std::int64_t cx, std::int64_t cy, std::uint32_t (&near)[9]) const {
    std::uint32_t column[3], row[3];
    for (std::int64_t k = 0; k < 3; ++k) {
      column[k] = column_of(cx + k - 1);
      row[k] = row_of(cy + k - 1);
    }
    for (std::size_t r = 0, k = 0; r < 3; ++r) {
      for (std::size_t c = 0; c < 3; ++c) near[k++] = row[r] + column[c];
    }
  }
  // Cell coordinates from the (wrapped) anchor.
  void place_in_cell(std::uint32_t p) {
    Disk& d = disks[p];
    d.ix = cell_coordinate(d.anchor.x());
    d.iy = cell_coordinate(d.anchor.y());
    d.cell = cell_index(d.ix, d.iy);
  }
  Path path_of(std::uint32_t p) const {
    const Disk& d = disks[p];
    return {d.anchor, d.velocity, d.anchor_time, p, d.collisions};
  }

  // What a speculative lane overwrites, saved first (out of line, so that the serial loop's
  // code stays as small as it was: inlined, the saves made the compiler stop inlining the
  // event handlers, and the serial gas ran 20-25 % slower).
  [[gnu::noinline]] void log_disk(Lane& w, std::uint32_t p) { w.undo_disks.emplace_back(p, disks[p]); }
  [[gnu::noinline]] void log_best(Lane& w, std::uint32_t p) { w.undo_best.emplace_back(p, best[p]); }
  [[gnu::noinline]] void log_cell(Lane& w, std::uint32_t c) {
    const Cell& cell = cells[c];
    SavedCell& saved = w.undo_cells.emplace_back();
    saved.cell = c;
    saved.count = cell.count;
    saved.overflow = cell.overflow;
    for (std::uint32_t k = 0; k < cell.count; ++k) saved.particle[k] = cell.particle[k];
  }
  void save_disk(Lane& w, std::uint32_t p) {
    if (w.speculative) [[unlikely]] log_disk(w, p);
  }
  void save_best(Lane& w, std::uint32_t p) {
    if (w.speculative) [[unlikely]] log_best(w, p);
  }
  void save_cell(Lane& w, std::uint32_t c) {
    if (w.speculative) [[unlikely]] log_cell(w, c);
  }

  [[gnu::always_inline]] inline void link(Lane& w, std::uint32_t p) {
    Disk& d = disks[p];
    save_cell(w, d.cell);
    Cell& c = cells[d.cell];
    if (c.count < kSlots) {
      c.set_slot(c.count++, path_of(p));
    } else {
      d.next = c.overflow;
      c.overflow = p;
    }
  }
  [[gnu::always_inline]] inline void unlink(Lane& w, std::uint32_t p) {
    save_cell(w, disks[p].cell);
    Cell& c = cells[disks[p].cell];
    if (const std::uint32_t held = slots_holding(c, p); held != 0) {
      const std::uint32_t s = static_cast<std::uint32_t>(__builtin_ctz(held));
      --c.count;
      c.set_slot(s, c.slot(c.count));
      if (c.overflow != kNone) {  // the first particle beyond the slots takes the free one
        const std::uint32_t q = c.overflow;
        c.overflow = disks[q].next;
        c.set_slot(c.count++, path_of(q));
      }
      return;
    }
    if (c.overflow == p) {
      c.overflow = disks[p].next;
      return;
    }
    std::uint32_t before = c.overflow;
    while (disks[before].next != p) before = disks[before].next;
    save_disk(w, before);
    disks[before].next = disks[p].next;
  }
  // After p's path changed: its slot copy (none when it is beyond the slots).
  [[gnu::always_inline]] inline void copy_path(Lane& w, std::uint32_t p) {
    Cell& c = cells[disks[p].cell];
    if (const std::uint32_t held = slots_holding(c, p); held != 0) {
      save_cell(w, disks[p].cell);
      c.set_slot(static_cast<std::uint32_t>(__builtin_ctz(held)), path_of(p));
    }
  }
  // The slots in use of cell c that hold particle p, as bits (one bit, or none when p lies
  // beyond the slots), found without a branch a slot: where p sits among a cell's slots is
  // as random as the cell's history, and a search that stopped at it mispredicted its exit
  // about once a step (cachegrind's branch simulation: 8 of a dilute collision's 80).
  [[gnu::always_inline]] static inline std::uint32_t slots_holding(const Cell& c, std::uint32_t p) {
    std::uint32_t held = 0;
#if defined(__SSE2__)
    // Eight ids from particle[0] on (past the slots: the collision counts, the count; all
    // inside the cell's block), four at a time.
    static_assert(offsetof(Cell, particle) + 8 * sizeof(std::uint32_t) <= sizeof(Cell));
    const __m128i id = _mm_set1_epi32(static_cast<int>(p));
    const auto* ids = reinterpret_cast<const __m128i*>(c.particle);
    held = static_cast<std::uint32_t>(_mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(_mm_loadu_si128(ids), id))));
    if constexpr (kSlots > 4) {
      held |= static_cast<std::uint32_t>(_mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(_mm_loadu_si128(ids + 1), id)))) << 4;
    }
#else
    for (std::uint32_t s = 0; s < kSlots; ++s) held |= static_cast<std::uint32_t>(c.particle[s] == p) << s;
#endif
    return held & ((1u << c.count) - 1u);
  }
  // Calls f(path) for every particle of cell c.
  template <class F>
  void for_each_in_cell(const Cell& c, F&& f) const {
    for (std::uint32_t s = 0; s < c.count; ++s) f(c.slot(s));
    for (std::uint32_t q = c.overflow; q != kNone; q = disks[q].next) f(path_of(q));
  }

  // --- paths ---------------------------------------------------------------------------

  Vec2 position_at(const Disk& d, double t) const { return d.anchor + d.velocity * (t - d.anchor_time); }

  // Times at which the path runs the margin past its cell's vertical / horizontal sides
  // (its crossings: it is listed in the next cell then).
  double crossing_x(const Disk& d) const {
    if (d.velocity.x() > 0.0) return d.anchor_time + ((d.ix + 1) * cell_side + margin - d.anchor.x()) / d.velocity.x();
    if (d.velocity.x() < 0.0) return d.anchor_time + (d.ix * cell_side - margin - d.anchor.x()) / d.velocity.x();
    return kNever;
  }
  double crossing_y(const Disk& d) const {
    if (d.velocity.y() > 0.0) return d.anchor_time + ((d.iy + 1) * cell_side + margin - d.anchor.y()) / d.velocity.y();
    if (d.velocity.y() < 0.0) return d.anchor_time + (d.iy * cell_side - margin - d.anchor.y()) / d.velocity.y();
    return kNever;
  }
  // Whether the path lies beyond its cell and margin at time t (sure to cross before t).
  bool beyond_margin_at(const Disk& d, double t) const { return beyond_margin(d, position_at(d, t)); }
  // Whether position x lies beyond the path's cell and margin.
  // (All four tests, without a branch between them: a sweep's movers lie past their margin
  // now about as often as not, and the short-circuit's branches mispredicted.)
  bool beyond_margin(const Disk& d, const Vec2& x) const {
    return (x.x() > (d.ix + 1) * cell_side + margin) | (x.x() < d.ix * cell_side - margin) |
           (x.y() > (d.iy + 1) * cell_side + margin) | (x.y() < d.iy * cell_side - margin);
  }
  // Whether the path's next crossing is an event: it comes before the next sweep (which
  // would list the disk in its cell instead). Without sweeps, always.
  bool crossing_due(const Disk& d) const { return next_sweep == kNever || beyond_margin_at(d, next_sweep); }

  // Whether the path leaves its cell through a vertical side (else a horizontal one): what
  // cross() follows, and what interior() and an event's hint decide by.
  bool crosses_along_x(const Disk& d) const { return crossing_x(d) <= crossing_y(d); }
  // The direction of that crossing along its axis: +1 or -1.
  int crossing_step(const Disk& d, bool along_x) const {
    return (along_x ? d.velocity.x() : d.velocity.y()) > 0.0 ? 1 : -1;
  }
  // The row of three cells past cell (ix, iy) that a crossing entering it newly neighbours.
  // (One part for the row's own line and three across it: four lookups, not six.)
  [[gnu::always_inline]] inline void row_beyond(std::int64_t ix, std::int64_t iy, bool along_x, int step, std::uint32_t (&beyond)[3]) const {
    if (along_x) {
      const std::uint32_t column = column_of(ix + step);
      for (std::int64_t k = -1; k <= 1; ++k) beyond[k + 1] = row_of(iy + k) + column;
    } else {
      const std::uint32_t row = row_of(iy + step);
      for (std::int64_t k = -1; k <= 1; ++k) beyond[k + 1] = row + column_of(ix + k);
    }
  }

  // The nearest image of a displacement between two paths: a neighbour is less than half
  // a box away, and a path runs at most a few boxes from its anchor, so a step or two of
  // L does it (cheaper than std::nearbyint, a library call on baseline x86-64).
  double nearest(double d) const {
    if (std::abs(d) <= half_box) return d;  // nearly always: the loops' two tests in one
    while (d > half_box) d -= box;
    while (d < -half_box) d += box;
    return d;
  }

  // Contact time of i (at position x now) and the particle of path b from now, in the
  // nearest image. That is their neighbouring-cell image, except in a box of five cells a
  // side, each wider than 2.06 diameters: two disks listed in neighbouring cells, each past
  // its cell's far side by up to a margin, may lie more than half a box apart there. Each has
  // then left its cell since it was listed, on a straight path, so they recede in that image
  // and touch in it never; the nearest image is where they may, and before they do, steps
  // list them as neighbours anew in it (through cells that are no neighbours: offsets of 2
  // and 3 cells in a box of 5), and those steps predict them.
  double contact(double now, std::uint32_t i, const Vec2& x, const Path& b) const {
    const Vec2 d = (b.anchor + b.velocity * (now - b.anchor_time)) - x;
    return contact_in(now, i, Vec2(nearest(d.x()), nearest(d.y())), b);
  }
  // The same in the image where b lies at r from i now. Two particles that have just
  // collided with each other and still touch are receding, whatever the round-off in their
  // relative velocity says.
  [[gnu::always_inline]] inline double contact_in(double now, std::uint32_t i, const Vec2& r, const Path& b) const {
    const Disk& a = disks[i];
    const double tau = contact_time(r, Vec2(b.velocity - a.velocity));
    if (tau == kNever) return kNever;
    if (tau == 0.0 && a.last_partner == b.particle && disks[b.particle].last_partner == i) return kNever;
    return now + tau;
  }

  // --- prediction ----------------------------------------------------------------------

  // What the filter found in the cells of a prediction: the slots of each cell that passed
  // (as bits), the cells with a slot that passed or a list beyond the slots (as bits, found
  // without a branch a cell: most cells have neither), and the particles the slots list. The
  // filter sets them as it reads each cell (a loop of its own over the cells after the filter
  // read their counts and lists again: 1 % of a dilute collision's instructions).
  template <std::size_t kCells>
  struct Passes {
    std::uint32_t slots[kCells];
    std::uint32_t busy = 0, listed = 0;
    // Cell k's slots that passed, from the filter's bits for its first slots (any bits above
    // its count are dropped).
    [[gnu::always_inline]] void set(std::size_t k, const Cell& c, std::uint32_t keep) {
      slots[k] = keep & ((1u << c.count) - 1u);
      busy |= static_cast<std::uint32_t>((slots[k] != 0) | (c.overflow != kNone)) << k;
      listed += c.count;
    }
  };
  // Cells send their slots through may_touch() first, and only those that pass through
  // contact(): most candidates cannot touch, and the branches of contact_time() mispredicted
  // for about every other one (the one-thread dilute gas 7-13 % faster at N = 10^6). That
  // holds in the two-slot cells of a dense gas too, even at nu = 0.78, where 35 % of the
  // candidates pass (N = 10^6 one-strip segments -7 to -13 % since the four-lane filter; with
  // the two-lane filter in cells of whole paths, 9 % slower; bench/RESULTS.md).
  // The slots of cell c whose particles may touch a particle at x with velocity va now, as
  // bits, two slots at a time (may_contact: the relative position and velocity made as
  // contact() makes them). A slot whose nearest image is not the plain difference is kept.
  // Bits at or above the count may be set too.
  [[gnu::always_inline]] inline std::uint32_t may_touch(const Cell& c, double now, const Vec2& x, const Vec2& va) const {
    // The first kFixedSlots slots whatever the count (a slot not in use holds a path that
    // was, or the zeros it started with, and Passes::set() masks its bit off, as it does the
    // vector filters'): a loop that stopped at the count mispredicted its exit about once a
    // cell. The rest only where they are used.
    std::uint32_t keep = 0;
    for (std::uint32_t s = 0; s < kFixedSlots; s += 2) keep |= may_touch_two(c, s, now, x, va);
    for (std::uint32_t s = kFixedSlots; s < c.count; s += 2) keep |= may_touch_two(c, s, now, x, va);
    return keep;
  }
  // may_touch() for slots s and s + 1, as bits s and s + 1.
  [[gnu::always_inline]] inline std::uint32_t may_touch_two(const Cell& c, std::uint32_t s, double now, const Vec2& x,
                                                            const Vec2& va) const {
    // Slots s and s + 1 (s twice for the last of an odd number).
    const auto two = [&](const double (&part)[kSlots]) {
      return s + 1 < kSlots ? Lanes2{part[s], part[s + 1]} : Lanes2{part[s], part[s]};
    };
    return may_touch_lanes2(two(c.anchor_time), two(c.velocity_x), two(c.velocity_y), two(c.anchor_x), two(c.anchor_y),
                            now, x, va)
           << s;
  }
  // Whether the particle of path b (one beyond its cell's slots) may touch: may_touch()'s test
  // in one lane, so that the candidates passed to contact() are the same whatever particles
  // the slots hold (they are in index order after a load).
  [[gnu::always_inline]] inline bool may_touch_path(const Path& b, double now, const Vec2& x, const Vec2& va) const {
    const auto one = [](double v) { return Lanes2{v, v}; };
    return (may_touch_lanes2(one(b.anchor_time), one(b.velocity.x()), one(b.velocity.y()), one(b.anchor.x()),
                             one(b.anchor.y()), now, x, va) &
            1u) != 0;
  }
  // The test of two paths given part by part: bits 0 and 1.
  [[gnu::always_inline]] inline std::uint32_t may_touch_lanes2(Lanes2 anchor_time, Lanes2 vx, Lanes2 vy, Lanes2 anchor_x,
                                                               Lanes2 anchor_y, double now, const Vec2& x, const Vec2& va) const {
    const Lanes2 above{half_box, half_box}, below{-half_box, -half_box};
    const Lanes2 dt = now - anchor_time;
    const Lanes2 rx = (anchor_x + vx * dt) - x.x();
    const Lanes2 ry = (anchor_y + vy * dt) - x.y();
    const Mask2 plain = both(both(lanes_less_equal(rx, above), lanes_less_equal(below, rx)),
                             both(lanes_less_equal(ry, above), lanes_less_equal(below, ry)));
    // Left out: the lanes sure to miss whose image is the plain difference.
    return ~lane_bits(both(never_contact(rx, ry, vx - va.x(), vy - va.y()), plain)) & 3u;
  }
#if defined(FRACTAL_FOUR_LANES)
  // Four slots' paths, part by part, in AVX lanes.
  struct FourPaths {
    Lanes4 anchor_time, velocity_x, velocity_y, anchor_x, anchor_y;
  };
  // Slots 0-3 of a cell of five.
  [[gnu::target("avx"), gnu::always_inline]] static inline FourPaths four_paths(const Cell& c) {
    static_assert(kSlots >= 4);
    return {lanes4_from(c.anchor_time), lanes4_from(c.velocity_x), lanes4_from(c.velocity_y), lanes4_from(c.anchor_x),
            lanes4_from(c.anchor_y)};
  }
  // Slots 0-1 of a and of b, cells of two.
  [[gnu::target("avx"), gnu::always_inline]] static inline FourPaths four_paths(const Cell& a, const Cell& b) {
    static_assert(kSlots == 2);
    return {lanes4_from(a.anchor_time, b.anchor_time), lanes4_from(a.velocity_x, b.velocity_x),
            lanes4_from(a.velocity_y, b.velocity_y), lanes4_from(a.anchor_x, b.anchor_x), lanes4_from(a.anchor_y, b.anchor_y)};
  }
  // may_touch_two()'s test on four slots in one go, on AVX: the same operations in the same
  // order, four lanes wide. Bits 0-3 (not masked by any count).
  [[gnu::target("avx"), gnu::always_inline]] inline std::uint32_t may_touch_lanes(const FourPaths& f, double now, const Vec2& x,
                                                                               const Vec2& va) const {
    const Lanes4 dt = lanes4_of(now) - f.anchor_time;
    return may_touch_at4(f, f.anchor_x + f.velocity_x * dt, f.anchor_y + f.velocity_y * dt, x, va);
  }
  // may_touch_lanes() from the slots' positions now (px, py), which two particles' tests share.
  [[gnu::target("avx"), gnu::always_inline]] inline std::uint32_t may_touch_at4(const FourPaths& f, Lanes4 px, Lanes4 py,
                                                                             const Vec2& x, const Vec2& va) const {
    const Lanes4 rx = px - lanes4_of(x.x());
    const Lanes4 ry = py - lanes4_of(x.y());
    const __m256d above = __m256d(lanes4_of(half_box)), below = __m256d(lanes4_of(-half_box));
    const __m256d plain = _mm256_and_pd(
        _mm256_and_pd(_mm256_cmp_pd(__m256d(rx), above, _CMP_LE_OS), _mm256_cmp_pd(below, __m256d(rx), _CMP_LE_OS)),
        _mm256_and_pd(_mm256_cmp_pd(__m256d(ry), above, _CMP_LE_OS), _mm256_cmp_pd(below, __m256d(ry), _CMP_LE_OS)));
    const __m256d never = never_contact4(rx, ry, f.velocity_x - lanes4_of(va.x()), f.velocity_y - lanes4_of(va.y()));
    return ~static_cast<std::uint32_t>(_mm256_movemask_pd(_mm256_and_pd(never, plain))) & 15u;
  }
  // Eight slots' paths, part by part, in AVX-512 lanes: two five-slot cells' first four
  // (lanes 0-3 and 4-7).
  struct EightPaths {
    Lanes8 anchor_time, velocity_x, velocity_y, anchor_x, anchor_y;
  };
  [[gnu::target("avx512f"), gnu::always_inline]] static inline EightPaths eight_paths(const Cell& a, const Cell& b) {
    static_assert(kSlots >= 4);
    return {lanes8_from(a.anchor_time, b.anchor_time), lanes8_from(a.velocity_x, b.velocity_x),
            lanes8_from(a.velocity_y, b.velocity_y), lanes8_from(a.anchor_x, b.anchor_x), lanes8_from(a.anchor_y, b.anchor_y)};
  }
  // may_touch_lanes() on eight slots at once, on AVX-512 (the same operations in the same
  // order): bits 0-7.
  [[gnu::target("avx512f"), gnu::always_inline]] inline std::uint32_t may_touch_lanes8(const EightPaths& f, double now,
                                                                                  const Vec2& x, const Vec2& va) const {
    const Lanes8 dt = lanes8_of(now) - f.anchor_time;
    return may_touch_at8(f, f.anchor_x + f.velocity_x * dt, f.anchor_y + f.velocity_y * dt, x, va);
  }
  // may_touch_lanes8() from the slots' positions now (px, py), which two particles' tests share.
  [[gnu::target("avx512f"), gnu::always_inline]] inline std::uint32_t may_touch_at8(const EightPaths& f, Lanes8 px, Lanes8 py,
                                                                               const Vec2& x, const Vec2& va) const {
    const Lanes8 rx = px - lanes8_of(x.x());
    const Lanes8 ry = py - lanes8_of(x.y());
    const __mmask8 plain = lanes8_at_most(rx, half_box) & lanes8_at_least(rx, -half_box) & lanes8_at_most(ry, half_box) &
                           lanes8_at_least(ry, -half_box);
    const __mmask8 never = never_contact8(rx, ry, f.velocity_x - lanes8_of(va.x()), f.velocity_y - lanes8_of(va.y()));
    return ~static_cast<std::uint32_t>(never & plain) & 0xffu;
  }
  // may_touch_four_cells() eight slots at a time, on AVX-512: two five-slot cells' first four
  // (the crowded gas's cells of two run four lanes: eight, four cells at a time, were no
  // faster at nu = 0.3).
  template <std::size_t kCells>
  [[gnu::target("avx512f"), gnu::noinline]] void may_touch_eight_cells(const std::uint32_t (&near)[kCells], double now,
                                                                       const Vec2& x, const Vec2& va, Passes<kCells>& pass) const {
    std::size_t k = 0;
    if constexpr (kSlots >= 4) {
      for (; k + 1 < kCells; k += 2) {
        const Cell &a = cells[near[k]], &b = cells[near[k + 1]];
        const std::uint32_t keep = may_touch_lanes8(eight_paths(a, b), now, x, va);
        std::uint32_t keep_a = keep & 15u, keep_b = keep >> 4;
        for (std::uint32_t s = 4; s < a.count; s += 2) keep_a |= may_touch_two(a, s, now, x, va);
        for (std::uint32_t s = 4; s < b.count; s += 2) keep_b |= may_touch_two(b, s, now, x, va);
        pass.set(k, a, keep_a);
        pass.set(k + 1, b, keep_b);
      }
      if (k < kCells) {
        const Cell& c = cells[near[k]];
        std::uint32_t keep = may_touch_lanes(four_paths(c), now, x, va);
        for (std::uint32_t s = 4; s < c.count; s += 2) keep |= may_touch_two(c, s, now, x, va);
        pass.set(k, c, keep);
      }
    } else {
      may_touch_four_cells(near, now, x, va, pass);
    }
  }
  // may_touch_eight_cells() for two particles over the same cells (a collision's pair, listed in
  // one cell): the cells read and each slot's position now made once for both (the same
  // operations: each particle's bits are those its own call finds). And on AVX alone,
  // may_touch_four_cells() so (may_touch_four_cells_pair()).
  template <std::size_t kCells>
  [[gnu::target("avx512f"), gnu::noinline]] void may_touch_eight_cells_pair(const std::uint32_t (&near)[kCells], double now,
                                                                            const Vec2& xa, const Vec2& va, Passes<kCells>& pass_a,
                                                                            const Vec2& xb, const Vec2& vb,
                                                                            Passes<kCells>& pass_b) const {
    static_assert(kSlots >= 4);
    std::size_t k = 0;
    for (; k + 1 < kCells; k += 2) {
      const Cell &a = cells[near[k]], &b = cells[near[k + 1]];
      const EightPaths f = eight_paths(a, b);
      const Lanes8 dt = lanes8_of(now) - f.anchor_time;
      const Lanes8 px = f.anchor_x + f.velocity_x * dt, py = f.anchor_y + f.velocity_y * dt;
      const std::uint32_t keep_a = may_touch_at8(f, px, py, xa, va), keep_b = may_touch_at8(f, px, py, xb, vb);
      std::uint32_t keep_aa = keep_a & 15u, keep_ab = keep_a >> 4, keep_ba = keep_b & 15u, keep_bb = keep_b >> 4;
      for (std::uint32_t s = 4; s < a.count; s += 2) {
        keep_aa |= may_touch_two(a, s, now, xa, va);
        keep_ba |= may_touch_two(a, s, now, xb, vb);
      }
      for (std::uint32_t s = 4; s < b.count; s += 2) {
        keep_ab |= may_touch_two(b, s, now, xa, va);
        keep_bb |= may_touch_two(b, s, now, xb, vb);
      }
      pass_a.set(k, a, keep_aa);
      pass_a.set(k + 1, b, keep_ab);
      pass_b.set(k, a, keep_ba);
      pass_b.set(k + 1, b, keep_bb);
    }
    if (k < kCells) four_cells_pair_from(k, near, now, xa, va, pass_a, xb, vb, pass_b);
  }
  // The same four slots at a time (on AVX), from cell k on.
  template <std::size_t kCells>
  [[gnu::target("avx"), gnu::always_inline]] inline void four_cells_pair_from(std::size_t k, const std::uint32_t (&near)[kCells],
                                                                             double now, const Vec2& xa, const Vec2& va,
                                                                             Passes<kCells>& pass_a, const Vec2& xb,
                                                                             const Vec2& vb, Passes<kCells>& pass_b) const {
    static_assert(kSlots >= 4);
    for (; k < kCells; ++k) {
      const Cell& c = cells[near[k]];
      const FourPaths f = four_paths(c);
      const Lanes4 dt = lanes4_of(now) - f.anchor_time;
      const Lanes4 px = f.anchor_x + f.velocity_x * dt, py = f.anchor_y + f.velocity_y * dt;
      std::uint32_t keep_a = may_touch_at4(f, px, py, xa, va), keep_b = may_touch_at4(f, px, py, xb, vb);
      for (std::uint32_t s = 4; s < c.count; s += 2) {
        keep_a |= may_touch_two(c, s, now, xa, va);
        keep_b |= may_touch_two(c, s, now, xb, vb);
      }
      pass_a.set(k, c, keep_a);
      pass_b.set(k, c, keep_b);
    }
  }
  template <std::size_t kCells>
  [[gnu::target("avx"), gnu::noinline]] void may_touch_four_cells_pair(const std::uint32_t (&near)[kCells], double now,
                                                                       const Vec2& xa, const Vec2& va, Passes<kCells>& pass_a,
                                                                       const Vec2& xb, const Vec2& vb,
                                                                       Passes<kCells>& pass_b) const {
    four_cells_pair_from(0, near, now, xa, va, pass_a, xb, vb, pass_b);
  }
  // may_touch() for each of the given cells, four slots at a time: a five-slot cell's first
  // four (the dilute gas's filter cost half its instructions a cell), or two cells of two.
  template <std::size_t kCells>
  [[gnu::target("avx"), gnu::noinline]] void may_touch_four_cells(const std::uint32_t (&near)[kCells], double now, const Vec2& x,
                                                                  const Vec2& va, Passes<kCells>& pass) const {
    if constexpr (kSlots >= 4) {
      for (std::size_t k = 0; k < kCells; ++k) {
        const Cell& c = cells[near[k]];
        std::uint32_t keep = may_touch_lanes(four_paths(c), now, x, va);
        for (std::uint32_t s = 4; s < c.count; s += 2) keep |= may_touch_two(c, s, now, x, va);
        pass.set(k, c, keep);
      }
    } else {
      std::size_t k = 0;
      for (; k + 1 < kCells; k += 2) {
        const Cell &a = cells[near[k]], &b = cells[near[k + 1]];
        const std::uint32_t keep = may_touch_lanes(four_paths(a, b), now, x, va);
        pass.set(k, a, keep);
        pass.set(k + 1, b, keep >> 2);
      }
      if (k < kCells) pass.set(k, cells[near[k]], may_touch(cells[near[k]], now, x, va));
    }
  }
#endif
  // The slots that may_touch() tests in every cell: four of five (a dilute gas's cells hold
  // 2.25 particles on average; 8 % hold more than four), or both of two.
  static constexpr std::uint32_t kFixedSlots = kSlots < 4 ? kSlots : 4;

  // Offers every particle of the given cells to i's best contact. The callers have fetched
  // the cells' blocks together before (at N = 10^6 each is a DRAM access): prefetch_for()
  // from an event's hint, a collision's prefetch_neighbourhoods(), predict_all(). kListsSelf: the
  // cells include i's own, so that i itself is listed (once) and skipped (the row beyond a
  // crossing never does).
  template <bool kListsSelf, std::size_t kCells>
  void offer_cells(Lane& w, std::uint32_t i, const Vec2& x, const std::uint32_t (&near)[kCells], BestContact& found) {
    const double now = w.now;
    const Vec2 va = disks[i].velocity;
    Passes<kCells> passes;
    bool passed = false;
#if defined(FRACTAL_FOUR_LANES)
    if (eight_lanes) {
      may_touch_eight_cells(near, now, x, va, passes);
      passed = true;
    } else if (four_lanes) {
      may_touch_four_cells(near, now, x, va, passes);
      passed = true;
    }
#endif
    if (!passed) {
      for (std::size_t k = 0; k < kCells; ++k) passes.set(k, cells[near[k]], may_touch(cells[near[k]], now, x, va));
    }
    offer_passes<kListsSelf>(w, i, x, near, passes, found);
  }
  // offer_cells() after its filter: the slots that passed and the particles beyond the slots.
  template <bool kListsSelf, std::size_t kCells>
  [[gnu::always_inline]] inline void offer_passes(Lane& w, std::uint32_t i, const Vec2& x, const std::uint32_t (&near)[kCells],
                                                  const Passes<kCells>& passes, BestContact& found) {
    std::uint64_t candidates = 0, contacts = 0;
    const double now = w.now;
    const auto offer = [&](const Path& b) {
      if (kListsSelf && b.particle == i) return;
      ++contacts;
      const double t = contact(now, i, x, b);
      if (t == kNever) return;
      found.offer(i, t, b.particle, b.collisions);
    };
    const Vec2 va = disks[i].velocity;
    candidates += passes.listed;
    for (std::uint32_t busy = passes.busy; busy != 0; busy &= busy - 1) {
      const std::size_t k = static_cast<std::size_t>(__builtin_ctz(busy));
      const Cell& c = cells[near[k]];
      for (std::uint32_t pass = passes.slots[k]; pass != 0; pass &= pass - 1) offer(c.slot(__builtin_ctz(pass)));
      for (std::uint32_t q = c.overflow; q != kNone; q = disks[q].next) {
        ++candidates;
        const Path b = path_of(q);
        if (may_touch_path(b, now, x, va)) offer(b);
      }
    }
    if (kListsSelf) --candidates;
    w.counters->candidate_pairs += candidates;
    w.counters->node_pairs += contacts;  // the gas's narrow phase: contact times computed
  }

  // The first disk beyond the slots of each of the given cells, fetched before the filter
  // reads the cells (the caller's fetch of them has about always arrived): offer_passes()
  // reads it after the filter, and that read, a DRAM access at N = 10^6, was half of the time
  // of a collision's offers. (`fallback` for a cell without one: a prefetch without a branch.)
  template <std::size_t kCells>
  [[gnu::always_inline]] inline void prefetch_overflows(const std::uint32_t (&near)[kCells], std::uint32_t fallback) const {
    if constexpr (kSlots > 2) {
      for (const std::uint32_t c : near) {
        const std::uint32_t q = cells[c].overflow;
        __builtin_prefetch(&disks[q != kNone ? q : fallback]);
      }
    }
  }

  // i against its whole 3x3 neighbourhood (its best contact saved by the caller).
  void predict_neighbourhood(Lane& w, std::uint32_t i) {
    ++w.counters->predictions;
    const Disk& d = disks[i];
    const Vec2 x = position_at(d, w.now);
    BestContact found;
    std::uint32_t near[9];
    neighbourhood_of(d, near);
    prefetch_overflows(near, i);
    offer_cells<true>(w, i, x, near, found);
    best[i] = found;
  }

  // A collision's i and j against their whole 3x3 neighbourhoods: where both are listed in
  // one cell (after their anchors, about always) and the filter runs four or eight lanes in
  // five-slot cells, one pass of the filter over the cells for both; the same best contacts
  // as two predict_neighbourhood().
  void predict_pair(Lane& w, std::uint32_t i, std::uint32_t j) {
#if defined(FRACTAL_FOUR_LANES)
    if constexpr (kSlots >= 4) {
      if (four_lanes && disks[i].cell == disks[j].cell) {
        w.counters->predictions += 2;
        std::uint32_t near[9];
        neighbourhood_of(disks[i], near);
        prefetch_overflows(near, i);
        const Vec2 xi = position_at(disks[i], w.now), xj = position_at(disks[j], w.now);
        Passes<9> pass_i, pass_j;
        if (eight_lanes) {
          may_touch_eight_cells_pair(near, w.now, xi, disks[i].velocity, pass_i, xj, disks[j].velocity, pass_j);
        } else {
          may_touch_four_cells_pair(near, w.now, xi, disks[i].velocity, pass_i, xj, disks[j].velocity, pass_j);
        }
        BestContact found_i, found_j;
        offer_passes<true>(w, i, xi, near, pass_i, found_i);
        offer_passes<true>(w, j, xj, near, pass_j, found_j);
        best[i] = found_i;
        best[j] = found_j;
        return;
      }
    }
#endif
    predict_neighbourhood(w, i);
    predict_neighbourhood(w, j);
  }

  // After i stepped into a new cell: the three cells it newly neighbours (beyond), on top
  // of its best contact. A stale one is not re-predicted here but when it comes due (see the
  // top of this file): checking it here read its partner's disk, a dependent DRAM access at
  // every crossing (N = 10^6, nu = 0.3: one thread 8.7-8.9 -> 9.5·10^5 collisions/s, with
  // 0.20 stale events a collision instead of 0.165; the dilute gas, whose best contacts are
  // mostly none, the same).
  template <std::size_t kCells>
  [[gnu::always_inline]] inline void predict_entered(Lane& w, std::uint32_t i, const std::uint32_t (&beyond)[kCells]) {
    ++w.counters->predictions;
    const Vec2 x = position_at(disks[i], w.now);
    BestContact found = best[i];
    offer_cells<false>(w, i, x, beyond, found);
    best[i] = found;
  }

  // i's event: its best contact or its next crossing (when due before the next sweep),
  // whichever comes first.
  // With `hint`, also the event's hint for the calendar (hint_of), from the same crossing times.
  Entry event_of(double now, std::uint32_t i, std::uint32_t* hint = nullptr) const {
    const Disk& d = disks[i];
    const bool due = crossing_due(d);
    const double cx = due ? crossing_x(d) : kNever, cy = due ? crossing_y(d) : kNever;
    const Entry crossing{std::max(now, std::min(cx, cy)), i, kNone};
    const Entry contact_event{best[i].time, i, best[i].partner};
    const bool contact = best[i].partner != kNone && contact_event.before(crossing);
    if (hint != nullptr) {
      *hint = contact ? contact_hint(d, contact_event.time)
                      : crossing.time == kNever ? hint_of(d, 0) : hint_of(d, crossing_side(d, cx <= cy));
    }
    return contact ? contact_event : crossing;
  }

  // --- strips --------------------------------------------------------------------------

  std::uint32_t strip_of(std::uint32_t p) const { return strip_of_row[wrapped(disks[p].iy)]; }

  // p's event, into the calendar of its strip (moved there when p changed strips).
  [[gnu::always_inline]] inline void schedule(Lane& w, std::uint32_t p) {
    std::uint32_t hint;
    const Entry e = event_of(w.now, p, &hint);
    if (strips == 1) {
      queues[0].update(e, hint);
      return;
    }
    const std::uint32_t s = strip_of(p);
    if (w.speculative) {
      // A strip's lane runs only events of particles it holds (interior()), so holder[p] is
      // w.strip and is not read (at N = 10^7 that byte missed the cache: a dilute gas
      // event 546 -> 484 ns without it).
      if (s != w.strip) [[unlikely]] throw std::logic_error("elastic gas: a strip's own event moved a particle to another strip");
    } else if (s != holder[p]) {
      queues[holder[p]].update(Entry{kNever, p, kNone});
      holder[p] = static_cast<std::uint8_t>(s);
    }
    queues[s].update(e, hint);
  }

  // Whether strip s may run e on its own: everything e writes lies in rows of s and belongs
  // to particles that s holds, and everything it reads lies there too or in the frozen top
  // row of the strip below.
  bool interior(const Entry& e, std::uint32_t s) const {
    const Disk& a = disks[e.owner];
    if (e.partner == kNone) {
      const std::uint8_t k = row_kind[wrapped(a.iy)];
      if (k == kDeepRow) return true;
      if (k == kTopRow) return false;
      // The bottom row and the one below the top row: a crossing along x, or along y away
      // from the strip's bottom edge or from its frozen top row (as cross() decides it).
      if (crosses_along_x(a)) return true;
      return (a.velocity.y() > 0.0) == (k == kBottomRow);
    }
    return holder[e.partner] == s && settled_row(a, e.time) && settled_row(disks[e.partner], e.time);
  }
  // A collision's particle (or a stale event's owner) reads rows r - 1 .. r + 1 of the row r
  // its anchor at time t lies in and writes row r: what strip s may, in the bottom row and the
  // one below the top row, when that row is r or the next row into the strip (strips have at
  // least kMinStripRows rows: never the frozen top row). A disk may lie up to its margin past
  // its row (the sweeps list it anew only when it would run past that): with its own row
  // alone, N = 10^6, nu = 0.0078 two-thread gases ran 5 % slower than before the lazy sweeps,
  // their rounds cut short.
  bool settled_row(const Disk& d, double t) const {
    const std::uint32_t r = wrapped(d.iy);
    const std::uint8_t k = row_kind[r];
    if (k == kDeepRow) return true;
    if (k == kTopRow) return false;
    static_assert(kMinStripRows >= 4);
    const auto at = static_cast<std::uint32_t>(cell_coordinate(wrap(d.anchor.y() + d.velocity.y() * (t - d.anchor_time), box)));
    return at == r || at == (k == kBottomRow ? r + 1 : r - 1);
  }

  // The strip whose calendar holds the earliest event of all strips.
  std::uint32_t earliest_strip() const {
    std::uint32_t first = 0;
    for (std::uint32_t s = 1; s < strips; ++s) {
      if (queues[s].top().before(queues[first].top())) first = s;
    }
    return first;
  }
  const Entry& earliest() const { return queues[earliest_strip()].top(); }

  // An interrupt stops it between two reports: the counters are as before it, and
  // first_prediction_pending stays set, so that thermalize() (or the state saved, then
  // loaded) predicts every disk again, the same way.
  void predict_all() override {
    first_prediction_pending = true;
    const SimulationCounters before = counters;
    start_sweeps();
    for (std::uint32_t p = 0; p < n; ++p) {
      std::uint32_t near[9];  // (offer_cells() fetches nothing itself)
      neighbourhood_of(disks[p], near);
      for (const std::uint32_t c : near) prefetch_cell(c);
      predict_neighbourhood(serial, p);
      if ((p + 1) % kPredictedReportEvery == 0) {
        if (options.progress) report_predicted(p + 1);
        if (options.interrupt_requested()) {
          counters = before;
          return;
        }
      }
    }
    rebuild_queue();
    first_prediction_pending = false;
  }
  // Progress while predict_all() runs (N = 10^7: several seconds before the first event).
  void report_predicted(std::size_t predicted) const {
    Progress r;
    r.phase = "thermalize";
    r.time = now;
    r.clusters = n;
    r.predicted = predicted;
    r.pass = 1;
    r.passes = 1;
    options.progress(r);
  }

  // Every particle's event from its best contact and its cell: the queue after the
  // predictions or a load.
  void rebuild_queue() {
    if (strips == 1) {
      queues[0].assign(n, [this](std::uint32_t p) { return event_of(now, p); });
      return;
    }
    for (std::uint32_t p = 0; p < n; ++p) holder[p] = static_cast<std::uint8_t>(strip_of(p));
    for (std::uint32_t s = 0; s < strips; ++s) {
      queues[s].assign(n, [&](std::uint32_t p) { return holder[p] == s ? event_of(now, p) : Entry{kNever, p, kNone}; });
    }
  }

  // Cells rebuilt from the particles' cells: in each cell, particles in index order.
  void relink_all() {
    std::fill(cells.begin(), cells.end(), Cell{});
    for (std::uint32_t p = 0; p < n; ++p) link(serial, p);
  }

  // --- events --------------------------------------------------------------------------

  // (hint: the event's calendar hint, whose side is the one crosses_along_x() and
  // crossing_step() would find from the same path, two divisions later; 0 or kNoHint for none.)
  [[gnu::always_inline]] inline void cross(Lane& w, std::uint32_t i, std::uint32_t hint) {
    ++w.counters->refreshes;
    save_disk(w, i);
    save_best(w, i);
    const Disk& d = disks[i];
    const std::uint32_t side = hint == kNoHint ? 0 : hint & 7;
    const bool along_x = side != 0 ? side_along_x(side) : crosses_along_x(d);
    const int step = side != 0 ? side_step(side) : crossing_step(d, along_x);
    step_cell(w, i, along_x, step, side == 0);
    schedule(w, i);
  }
  // i listed in the next cell along x or y (step +1 or -1), and predicted against the row of
  // cells it newly neighbours. `fetch`: those cells were not fetched before.
  [[gnu::always_inline]] inline void step_cell(Lane& w, std::uint32_t i, bool along_x, int step, bool fetch) {
    Disk& d = disks[i];
    const std::int32_t ix = along_x ? d.ix + step : d.ix, iy = along_x ? d.iy : d.iy + step;
    const std::uint32_t entered = cell_index(ix, iy);
    std::uint32_t beyond[3];
    row_beyond(ix, iy, along_x, step, beyond);
    // The five cells this crossing reads (the one it leaves, the one it enters, the row
    // beyond) were fetched together before it ran, by prefetch_for() from the event's hint:
    // fetching them here again cost 4 % of a dilute event's instructions. Only an event
    // without a side in its hint (the first after assign(), or boxes too large for hints)
    // fetches them here; a sweep's step does not either (its scan fetched them, two tiles
    // ahead and a tile row above: 1.3 % of a dilute collision's instructions).
    if (fetch) {
      prefetch_cell(d.cell);
      prefetch_cell(entered);
      for (const std::uint32_t c : beyond) prefetch_cell(c);
    }
    unlink(w, i);
    d.ix = ix;
    d.iy = iy;
    d.cell = entered;
    link(w, i);
    predict_entered(w, i, beyond);
  }
  // i listed in the cell diagonally next to its own (steps sx and sy, each +1 or -1), and
  // predicted against the five cells it newly neighbours there: what an x step and then a y
  // step do, in one unlink, link and prediction, less the cell the x step's row beyond holds
  // that is no neighbour after the y step. (A sweep lists a disk anew in both axes in about a
  // quarter of its moves: it has often run past its cell's side along one axis, within the
  // margin, when the other takes it past the margin.) As step_cell(), its cells were fetched.
  [[gnu::always_inline]] inline void step_diagonal(Lane& w, std::uint32_t i, int sx, int sy) {
    Disk& d = disks[i];
    const std::int32_t ix = d.ix + sx, iy = d.iy + sy;
    // The column beyond (its corner cell included) and the row beyond, less that corner.
    const std::uint32_t column = column_of(ix + sx), row = row_of(iy + sy);
    const std::uint32_t beyond[5] = {row_of(iy - 1) + column, row_of(iy) + column, row_of(iy + 1) + column,
                                     row + column_of(ix - sx), row + column_of(ix)};
    unlink(w, i);
    d.ix = ix;
    d.iy = iy;
    d.cell = cell_index(ix, iy);
    link(w, i);
    predict_entered(w, i, beyond);
  }

  // --- sweeps --------------------------------------------------------------------------

  // The first sweep's time and the time between sweeps (none without a margin or motion).
  void start_sweeps() {
    double sum = 0.0;
    for (const Disk& d : disks) sum += d.velocity.squaredNorm();
    const double rms = std::sqrt(sum / static_cast<double>(n));
    if (kSlots <= 2 || !(margin > 0.0 && rms > 0.0)) return;
    sweep_every = kSweepShare * margin / rms;
    next_sweep = now + sweep_every;
  }

  // The sweep at next_sweep (before any event at or after its time): every disk that would
  // run past its cell's margin before the next sweep (or lies past it now) is listed in the
  // cell it lies in, stepping there as crossings do (each step predicts it against a row of
  // new neighbours), and gets its event again where that changes (it stepped, or its next
  // crossing falls before the next sweep now, or fell before this one). A disk that stays
  // within its margin until the next sweep stays listed where it is, even where it has left
  // its cell: its collision may list it anew first, without a step's prediction (a
  // collision predicts over the whole neighbourhood anyway). Steps count as crossings
  // (refreshes, and in the checks of the crossings since the last collision).
  std::optional<StopReason> sweep() {
    Lane& w = serial;
    const double t = next_sweep;
    w.now = t;
    now = t;
    same_time = 0;
    next_sweep = t + sweep_every;
    std::uint64_t stepped = 0;
    // Tile by tile in memory order (the cells a step reads lie in the tile or next to it):
    // the disks that may step or have a crossing due, found from the cells' copies of the
    // paths (sweep_movers(), or on AVX-512 sweep_movers8() for the whole tile; the disks of
    // the others are not read; the tolerance keeps every disk whose exact test in
    // sweep_disk() might differ), and then, kSweepLag tiles later (their disks fetched
    // meanwhile), those disks, with those beyond the cells' slots (each overflow list walked
    // then, its first disk fetched in the scan: walked in the scan, its misses were 9 % of a
    // sweep). A disk stepped into a tile not yet swept is swept again there, and changes
    // nothing.
    const double tolerance = 1e-9 * std::max(1.0, box);
    const std::uint32_t per_tile = kTile * kTile;
    const std::uint32_t tile_count = static_cast<std::uint32_t>(cells.size() / per_tile);
    // Each tile's disks and overflow lists from its scan to its sweep, in a ring.
    for (std::uint32_t tile = 0; tile < tile_count + kSweepLag; ++tile) {
      std::vector<std::uint32_t>& found = sweep_found[tile % (kSweepLag + 1)];
      std::vector<std::uint32_t>& found_overflows = sweep_overflows[tile % (kSweepLag + 1)];
      found.clear();
      found_overflows.clear();
      if (tile < tile_count) {
        const std::uint32_t wx0 = (tile % static_cast<std::uint32_t>(tiles)) * kTile;
        const std::uint32_t wy0 = (tile / static_cast<std::uint32_t>(tiles)) * kTile;
        std::uint32_t tile_movers[kTile * kTile];
        std::uint32_t undecided = 0;
#if defined(FRACTAL_FOUR_LANES)
        if (eight_lanes) undecided = sweep_movers8(tile * per_tile, wx0, wy0, t, tolerance, tile_movers);
#endif
        // The tile's movers and overflow lists, appended without a branch a cell or a
        // slot (each slot's particle stored, the count moved on where it moves: the loops
        // over a cell's movers mispredicted their exits, a few times a collision), then
        // their disks fetched.
        std::uint32_t tile_found[kTile * kTile * kSlots + 1], tile_overflows[kTile * kTile + 1];
        std::uint32_t found_count = 0, overflow_count = 0;
        for (std::uint32_t k = 0; k < per_tile; ++k) {
          // Two tiles ahead (the steps right read the next one), and in the tile row above
          // (which the steps up read; the sweep reaches it a row of tiles later, still in the
          // cache).
          const std::size_t c = tile * per_tile + k;
          if (c + 2 * per_tile < cells.size()) prefetch_cell(static_cast<std::uint32_t>(c + 2 * per_tile));
          if (c + (tiles + 2) * per_tile < cells.size()) prefetch_cell(static_cast<std::uint32_t>(c + (tiles + 2) * per_tile));
          const Cell& cell = cells[c];
          std::uint32_t movers = 0;
          if (eight_lanes && (undecided >> k & 1u) == 0) {
            movers = tile_movers[k];
          } else if (cell.count != 0) {
            const double x0 = (wx0 + k % kTile) * cell_side, y0 = (wy0 + k / kTile) * cell_side;
            movers = sweep_movers(cell, t, x0, y0, tolerance);
          }
          for (std::uint32_t slot = 0; slot < kSlots; ++slot) {
            tile_found[found_count] = cell.particle[slot];
            found_count += movers >> slot & 1u;
          }
          tile_overflows[overflow_count] = cell.overflow;
          overflow_count += cell.overflow != kNone;
        }
        found.assign(tile_found, tile_found + found_count);
        found_overflows.assign(tile_overflows, tile_overflows + overflow_count);
        for (const std::uint32_t p : found) prefetch_disk(p);
        for (const std::uint32_t p : found_overflows) prefetch_disk(p);
      }
      if (tile < kSweepLag) continue;
      // The next tile's disks fetched again, a tile before their steps: fetched only at their
      // scan, two tiles before, a fifth of the sweep's own samples waited at their first loads
      // (the disk's and its best contact's; bench/RESULTS.md, forty-third session). Without
      // the fetch at the scan, 2 % slower than both.
      for (const std::uint32_t p : sweep_found[(tile - kSweepLag + 1) % (kSweepLag + 1)]) prefetch_disk(p);
      std::vector<std::uint32_t>& swept = sweep_found[(tile - kSweepLag) % (kSweepLag + 1)];
      for (const std::uint32_t first : sweep_overflows[(tile - kSweepLag) % (kSweepLag + 1)]) {
        for (std::uint32_t q = first; q != kNone; q = disks[q].next) swept.push_back(q);
      }
      // In index order, so that no sweep depends on the order of a cell's list, which is
      // not part of the state (a load lists the disks in index order).
      sort_indices(swept.data(), swept.size());
      for (const std::uint32_t p : swept) stepped += sweep_disk(w, p, t);
    }
    counters.refreshes += stepped;
    if (stepped == 0) return std::nullopt;
    const std::uint64_t before = since_contact;
    since_contact += stepped;
    if (since_contact / kMotionCheckEvery != before / kMotionCheckEvery && all_velocities_equal()) {
      return StopReason::no_more_events;
    }
    if (since_contact > stall_limit()) return StopReason::stalled;
    return std::nullopt;
  }
  // The slots of cell (x0, y0 its corner) whose disks a sweep at time t must look at, as bits:
  // those that do not lie within its margin (less a tolerance) now or would not at the next
  // sweep.
  std::uint32_t sweep_movers(const Cell& cell, double t, double x0, double y0, double tolerance) const {
    const double low = tolerance - margin, high = cell_side + margin - tolerance;  // the margin box, less the tolerance
    std::uint32_t movers = 0;
    for (std::uint32_t s = 0; s < cell.count; ++s) {
      const double dt = t - cell.anchor_time[s];
      const double dx = nearest(cell.anchor_x[s] + cell.velocity_x[s] * dt - x0);
      const double dy = nearest(cell.anchor_y[s] + cell.velocity_y[s] * dt - y0);
      const double ex = dx + cell.velocity_x[s] * sweep_every, ey = dy + cell.velocity_y[s] * sweep_every;
      const auto within = [&](double v) { return v >= low && v <= high; };
      if (!(within(dx) && within(dy) && within(ex) && within(ey))) movers |= 1u << s;
    }
    return movers;
  }
#if defined(FRACTAL_FOUR_LANES)
  // sweep_movers() for the cells of a tile (its first cell, its corner's cell coordinates),
  // each cell's five slots at once, on AVX-512 (the same operations in the same order) and
  // without sweep_movers()'s branches; returns, as bits, the cells it leaves undecided (a slot
  // in use not in the plain image, which sweep_movers() then decides).
  [[gnu::target("avx512f"), gnu::noinline]] std::uint32_t sweep_movers8(std::size_t first, std::uint32_t wx0, std::uint32_t wy0,
                                                                        double t, double tolerance,
                                                                        std::uint32_t (&movers)[kTile * kTile]) const {
    static_assert(kSlots <= 8);
    constexpr __mmask8 kAll = (1u << kSlots) - 1u;
    const double low = tolerance - margin, high = cell_side + margin - tolerance;  // as sweep_movers()
    std::uint32_t undecided = 0;
    for (std::uint32_t k = 0; k < kTile * kTile; ++k) {
      const Cell& cell = cells[first + k];
      const double x0 = (wx0 + k % kTile) * cell_side, y0 = (wy0 + k / kTile) * cell_side;
      const Lanes8 vx = Lanes8(_mm512_maskz_loadu_pd(kAll, cell.velocity_x)), vy = Lanes8(_mm512_maskz_loadu_pd(kAll, cell.velocity_y));
      const Lanes8 dt = lanes8_of(t) - Lanes8(_mm512_maskz_loadu_pd(kAll, cell.anchor_time));
      const Lanes8 dx = (Lanes8(_mm512_maskz_loadu_pd(kAll, cell.anchor_x)) + vx * dt) - lanes8_of(x0);
      const Lanes8 dy = (Lanes8(_mm512_maskz_loadu_pd(kAll, cell.anchor_y)) + vy * dt) - lanes8_of(y0);
      const __mmask8 used = static_cast<__mmask8>((1u << cell.count) - 1u);
      const __m512d half = __m512d(lanes8_of(half_box));
      const __mmask8 plain = _mm512_cmp_pd_mask(_mm512_abs_pd(__m512d(dx)), half, _CMP_LE_OQ) &
                             _mm512_cmp_pd_mask(_mm512_abs_pd(__m512d(dy)), half, _CMP_LE_OQ);
      undecided |= static_cast<std::uint32_t>((used & ~plain) != 0) << k;
      const Lanes8 ex = dx + vx * lanes8_of(sweep_every), ey = dy + vy * lanes8_of(sweep_every);
      const __mmask8 stays = lanes8_at_least(dx, low) & lanes8_at_most(dx, high) & lanes8_at_least(dy, low) &
                             lanes8_at_most(dy, high) & lanes8_at_least(ex, low) & lanes8_at_most(ex, high) &
                             lanes8_at_least(ey, low) & lanes8_at_most(ey, high);
      movers[k] = static_cast<std::uint32_t>(used & ~stays);
    }
    return undecided;
  }
#endif
  // What a sweep's step of p reads first: its disk, its best contact and its calendar entry.
  [[gnu::always_inline]] inline void prefetch_disk(std::uint32_t p) const {
    __builtin_prefetch(&disks[p]);
    __builtin_prefetch(&best[p]);
    if (strips == 1) queues[0].prefetch_update(p);
  }
  // One disk of a sweep at time t listed in the cell it lies in unless it stays within its
  // margin until the next sweep, its event made again where that changes; returns its steps.
  [[gnu::always_inline]] inline std::uint64_t sweep_disk(Lane& w, std::uint32_t p, double t) {
    const Disk& d = disks[p];
    const Vec2 x = position_at(d, t);
    // Its event before the sweep, unless a crossing: its best contact or none.
    const bool was_due = beyond_margin(d, x);
    if (!was_due && !crossing_due(d)) return 0;
    const auto cx = static_cast<std::int64_t>(floor_of(x.x() * per_cell_side));
    const auto cy = static_cast<std::int64_t>(floor_of(x.y() * per_cell_side));
    const BestContact had = best[p];
    std::uint64_t steps = 0;
    if (const std::int64_t ax = cx - d.ix, ay = cy - d.iy; (ax == 1 || ax == -1) && (ay == 1 || ay == -1)) {
      step_diagonal(w, p, static_cast<int>(ax), static_cast<int>(ay));
      steps = 2;
    } else {
      for (; d.ix != cx; ++steps) step_cell(w, p, true, cx > d.ix ? 1 : -1, false);
      for (; d.iy != cy; ++steps) step_cell(w, p, false, cy > d.iy ? 1 : -1, false);
    }
    // (A disk that stepped into another strip has its event moved to that strip's calendar.)
    const BestContact& has = best[p];
    if (was_due || crossing_due(d) || has.time != had.time || has.partner != had.partner ||
        (strips > 1 && steps != 0 && strip_of(p) != holder[p])) {
      schedule(w, p);
    }
    return steps;
  }
  // Whether the sweep comes before event e.
  bool sweep_before(const Entry& e) const { return next_sweep != kNever && e.time >= next_sweep; }

  // Moves a particle's anchor to now (wrapped); its cell is recomputed from the new anchor.
  [[gnu::always_inline]] inline void anchor(Lane& w, std::uint32_t p) {
    Disk& d = disks[p];
    d.anchor = wrap(position_at(d, w.now), box);
    d.anchor_time = w.now;
    const std::uint32_t old_cell = d.cell;
    place_in_cell(p);
    if (d.cell != old_cell) {
      const std::uint32_t new_cell = d.cell;
      d.cell = old_cell;
      unlink(w, p);
      d.cell = new_cell;
      link(w, p);
    }
  }

  [[gnu::always_inline]] inline void collide(Lane& w, std::uint32_t i, std::uint32_t j) {
    // Both neighbourhoods, fetched together before the first is read (the cells' copies of
    // the paths are rewritten below, then both particles are predicted over them).
    prefetch_neighbourhoods(i, j);
    save_disk(w, i);
    save_disk(w, j);
    save_best(w, i);
    save_best(w, j);
    anchor(w, i);
    anchor(w, j);
    Disk& a = disks[i];
    Disk& b = disks[j];
    const Vec2 d = minimum_image(Vec2(b.anchor - a.anchor), box);
    const Vec2 normal = d / d.norm();
    const Vec2 delta = (a.velocity - b.velocity).dot(normal) * normal;
    a.velocity -= delta;
    b.velocity += delta;
    ++w.counters->elastic_collisions;
    for (Disk* x : {&a, &b}) {
      if (++x->collisions == target) ++w.reached;
    }
    a.last_partner = j;
    b.last_partner = i;
    copy_path(w, i);
    copy_path(w, j);
    if (options.log_merges) w.log->push_back({w.now, std::min(id_of[i], id_of[j]), std::max(id_of[i], id_of[j]), 2});
    predict_pair(w, i, j);
    schedule(w, i);
    schedule(w, j);
  }

  // Runs e in lane w (its time is the lane's now from here on).
  [[gnu::always_inline]] inline EventKind process(Lane& w, const Entry& e, std::uint32_t hint) {
    ++w.counters->events;
    w.now = e.time;
    if (e.partner == kNone) {
      cross(w, e.owner, hint);
      return EventKind::crossing;
    }
    if (disks[e.partner].collisions != best[e.owner].partner_collisions) {
      ++w.counters->stale_events;
      save_best(w, e.owner);
      if (!best[e.owner].promote()) predict_neighbourhood(w, e.owner);
      schedule(w, e.owner);
      return EventKind::stale;
    }
    collide(w, e.owner, e.partner);
    return EventKind::collision;
  }

  bool all_velocities_equal() const {
    for (const Disk& d : disks) {
      if (d.velocity != disks.front().velocity) return false;
    }
    return true;
  }

  // A cell's whole block (a five-slot cell's four lines: with only the first three, which
  // hold the count and three slots, N = 10^6 one-strip segments took 6-10 % longer an event
  // in the dilute gas and 4.5 % at nu = 0.078; a two-slot cell's two).
  [[gnu::always_inline]] inline void prefetch_cell(std::uint32_t c) const {
    const char* block = reinterpret_cast<const char*>(&cells[c]);
    for (std::size_t line = 0; line < sizeof(Cell); line += 64) {
      __builtin_prefetch(block + line);
    }
  }
  // The hint an event carries in the calendar, for prefetch_for() to fetch what the event
  // reads without reading its owner's disk first: the owner's cell coordinates (wrapped) and,
  // for a crossing, the side it leaves through (as cross() will decide it from the same
  // path). Bits 0-2: the side (0 none, 1 +x, 2 -x, 3 +y, 4 -y); bits 3-16 and 17-30: the
  // cell's column and row. Boxes of more than 2^14 cells a side carry none.
  // (event_of() makes it, with the crossing's side from crossing_side(), or 0 for another
  // event.)
  static constexpr std::uint32_t kNoHint = UINT32_MAX;
  std::uint32_t hint_of(const Disk& d, std::uint32_t side) const { return hint_at(d.ix, d.iy, side); }
  std::uint32_t hint_at(std::int64_t cx, std::int64_t cy, std::uint32_t side) const {
    if (m > (std::int64_t{1} << 14)) return kNoHint;
    return (wrapped(cy) << 17) | (wrapped(cx) << 3) | side;
  }
  // A contact's hint: the cell its owner lies in at time t, where a collision then lists it
  // anew (anchor()) and predicts around (disks run up to a margin past the cells they are
  // listed in).
  std::uint32_t contact_hint(const Disk& d, double t) const {
    if (m > (std::int64_t{1} << 14)) return kNoHint;  // (before the position's work)
    const Vec2 x = position_at(d, t);
    return hint_at(static_cast<std::int64_t>(floor_of(x.x() * per_cell_side)),
                   static_cast<std::int64_t>(floor_of(x.y() * per_cell_side)), 0);
  }
  std::uint32_t crossing_side(const Disk& d, bool along_x) const {
    return (along_x ? 1 : 3) + (crossing_step(d, along_x) > 0 ? 0 : 1);
  }
  // A hint's side (1-4) back as crosses_along_x() and crossing_step() give it.
  static bool side_along_x(std::uint32_t side) { return side <= 2; }
  static int side_step(std::uint32_t side) { return side % 2 == 1 ? 1 : -1; }
  // The owner's cell that a hint names (a calendar's hint of 0 names cell (0, 0): any value
  // is safe, a prefetch reads nothing).
  [[gnu::always_inline]] inline void prefetch_hinted_cell(std::uint32_t hint) const {
    if (hint != kNoHint) __builtin_prefetch(&cells[cell_index((hint >> 3) & 0x3fff, hint >> 17)]);
  }
  // What a hinted event reads: for a crossing, the cell it leaves, the one it enters and the
  // row beyond; for a contact (partner given), the partner's disk and best contact (a
  // collision saves it) and the owner's 3x3 cells, which a collision or a stale contact
  // re-predicts over (the partner's neighbourhood lies mostly within them; at nu = 0.078-0.78
  // this took 4-9 % off an event at N = 10^6, bench/RESULTS.md); for another event its
  // owner's cell.
  [[gnu::always_inline]] inline void prefetch_hinted(std::uint32_t hint, std::uint32_t partner = kNone) const {
    const std::uint32_t side = hint & 7;
    const std::int64_t x = (hint >> 3) & 0x3fff, y = hint >> 17;
    if (partner != kNone) {
      __builtin_prefetch(&disks[partner]);
      __builtin_prefetch(&best[partner]);
      if (hint == kNoHint) return;
      std::uint32_t near[9];
      neighbourhood_at(x, y, near);
      for (const std::uint32_t c : near) prefetch_cell(c);
      return;
    }
    if (hint == kNoHint || side == 0) {
      prefetch_hinted_cell(hint);
      return;
    }
    const bool along_x = side_along_x(side);
    const int step = side_step(side);
    const std::int64_t ix = along_x ? x + step : x, iy = along_x ? y : y + step;
    std::uint32_t beyond[3];
    row_beyond(ix, iy, along_x, step, beyond);
    prefetch_cell(cell_index(x, y));
    prefetch_cell(cell_index(ix, iy));
    for (const std::uint32_t c : beyond) prefetch_cell(c);
  }
  // The union of two neighbourhoods (two colliding particles' share four to nine cells):
  // fetched once, so that a collision asks for 9 to 14 cells' lines instead of 18. q's cell
  // is p's or one next to it (touching disks lie within a cell side of each other), so q adds
  // the column and the row on its side of p's, if any. (Found by searching p's cells for each
  // of q's, the union's exits mispredicted about six times a collision at nu = 0.3.)
  [[gnu::always_inline]] inline void prefetch_neighbourhoods(std::uint32_t p, std::uint32_t q) const {
    const Disk &a = disks[p], &b = disks[q];
    std::uint32_t near[9];
    neighbourhood_of(a, near);
    for (const std::uint32_t c : near) prefetch_cell(c);
    const std::int64_t ox = cell_offset(b.ix, a.ix), oy = cell_offset(b.iy, a.iy);
    if (ox < -1 || ox > 1 || oy < -1 || oy > 1) [[unlikely]] {  // (a prefetch: any cells are safe)
      neighbourhood_of(b, near);
      for (const std::uint32_t c : near) prefetch_cell(c);
      return;
    }
    for (std::int64_t k = -1; k <= 1; ++k) {
      if (ox != 0) prefetch_cell(cell_index(b.ix + ox, b.iy + k));
      if (oy != 0) prefetch_cell(cell_index(b.ix + k, b.iy + oy));
    }
  }
  // Cell coordinate cq less cp, taken across the box edge when that is shorter.
  std::int64_t cell_offset(std::int64_t cq, std::int64_t cp) const {
    std::int64_t d = static_cast<std::int64_t>(wrapped(cq)) - static_cast<std::int64_t>(wrapped(cp));
    if (d > m / 2) d -= m;
    if (d < -(m / 2)) d += m;
    return d;
  }
  // What event e reads first, fetched together (each a DRAM access at N = 10^6), and what
  // the calendar's next event most likely reads, fetched while this one is processed.
  // (The prefetch helpers are always inlined: a call that only prefetches has no effect the
  // compiler must keep, and GCC dropped one such call whole, which cost the gas 25 %.)
  [[gnu::always_inline]] inline void prefetch_for(const ParticleEventCalendar& queue, const Entry& e, std::uint32_t& guessed) const {
    __builtin_prefetch(&best[e.owner]);
    if (e.owner != guessed) {
      // The guess was wrong (an event just scheduled came first): what the hint names, now,
      // instead of each line when the disk that names it has arrived.
      __builtin_prefetch(&disks[e.owner]);
      prefetch_hinted(queue.top_hint(), e.partner);
      prefetch_updates(queue, e);
    }  // (a right guess fetched all of it, the partner's lines included, one event ago)
    guessed = kNone;
    if (const Entry* next = queue.runner_up()) {
      guessed = next->owner;
      __builtin_prefetch(&disks[next->owner]);
      __builtin_prefetch(&best[next->owner]);
      prefetch_hinted(queue.runner_up_hint(), next->partner);
      prefetch_updates(queue, *next);
      // And two events ahead, a guess (at N = 10^6, nu = 0.0078 one-strip segments 2-6 %
      // faster, best of each batch of alternating runs, in five of six; bench/RESULTS.md).
      std::uint32_t hint = 0;
      if (const Entry* after = queue.after_runner_up(hint)) {
        __builtin_prefetch(&disks[after->owner]);
        prefetch_hinted(hint, after->partner);
      }
    }
  }
  // The calendar's generations that e's updates read (in a dilute gas, whose sweeps run
  // through all the cells, they have left the cache).
  [[gnu::always_inline]] inline void prefetch_updates(const ParticleEventCalendar& queue, const Entry& e) const {
    queue.prefetch_update(e.owner);
    if (e.partner != kNone) queue.prefetch_update(e.partner);
  }


  // e in the serial loop, and its checks: after a crossing, the one every kMotionCheckEvery
  // crossings since the last collision and the stall limit.
  [[gnu::always_inline]] inline std::optional<StopReason> serial_step(const Entry& e, std::uint32_t hint) {
    const EventKind kind = process(serial, e, hint);
    same_time = e.time == now ? same_time + 1 : 1;
    now = e.time;
    below_target -= serial.reached;
    serial.reached = 0;
    if (kind == EventKind::collision) since_contact = 0;
    if (same_time > same_time_limit() && below_target > 0) return StopReason::stalled;
    if (kind != EventKind::crossing) return std::nullopt;
    if (++since_contact % kMotionCheckEvery == 0 && all_velocities_equal()) return StopReason::no_more_events;
    if (since_contact > stall_limit()) return StopReason::stalled;
    return std::nullopt;
  }

  std::uint64_t same_time_limit() const { return kSameTimeEventsBase + kSameTimeEventsPerParticle * n; }
  // Crossings since the last collision (sweeps' steps included) past which a run has stalled.
  std::uint64_t stall_limit() const { return kStallEventsBase + kStallEventsPerParticle * n; }

  StopReason run() {
    return strips == 1 ? run_serial() : run_strips();
  }

  StopReason run_serial() {
    ParticleEventCalendar& queue = queues[0];
    std::uint32_t guessed = kNone;  // the runner-up whose data were fetched
    std::uint64_t validated_at = counters.events;
    while (below_target > 0) {
      if (options.validate_every != 0 && counters.events - validated_at >= options.validate_every) {
        validate_now();
        validated_at = counters.events;
      }
      if (options.between_events && counters.events % kProgressEvery == 0) options.between_events();
      if (counters.events >= options.max_events) return StopReason::max_events;
      if (options.interrupt_requested()) {
        return StopReason::interrupted;
      }
      const Entry e = queue.top();
      if (sweep_before(e)) {
        if (const auto stop = sweep()) return *stop;
        guessed = kNone;
        continue;
      }
      if (e.time == kNever) return StopReason::no_more_events;
      prefetch_for(queue, e, guessed);
      if (options.progress && (counters.events + 1) % kProgressEvery == 0) {
        options.progress({"thermalize", e.time, n, counters.events + 1, counters.elastic_collisions});
      }
      if (const auto stop = serial_step(e, queue.top_hint())) return *stop;
    }
    if (options.validate_every != 0) validate_now();
    return StopReason::done;
  }

  // The strips in parallel. Each round, every strip runs its own events in order, saving
  // what each overwrites, until it meets an event that is not interior(), a round's worth,
  // or the time another strip stopped at. The round then keeps, in each strip, the events
  // before the earliest event any strip stopped at: they touch nothing another strip reads,
  // so together, merged in calendar order, they are exactly what the serial loop runs next.
  // Events a strip ran past that point are undone. The serial loop then runs the earliest
  // event (and the next ones while they are not interior), and the next round begins.
  StopReason run_strips() {
    // Helpers for the rounds, as many as strip_threads() counts beside this one. Each
    // spins between rounds; if one never starts, this thread runs its lanes.
    const int helpers = std::min<int>(strip_threads(), static_cast<int>(strips)) - 1;
    tbb::task_group group;
    helpers_stop.store(false, std::memory_order_release);
    round_started.store(0, std::memory_order_release);
    for (int h = 0; h < helpers; ++h) group.run([this] { help(); });
    struct Release {
      CellGasOf& gas;
      tbb::task_group& group;
      ~Release() {
        gas.helpers_stop.store(true, std::memory_order_release);
        group.wait();
      }
    } release{*this, group};
    std::uint64_t validated_at = counters.events;
    std::uint64_t reported = counters.events / kProgressEvery;
    for (;;) {
      if (below_target == 0) break;
      if (options.validate_every != 0 && counters.events - validated_at >= options.validate_every) {
        validate_now();
        validated_at = counters.events;
      }
      if (counters.events / kProgressEvery != reported) {
        reported = counters.events / kProgressEvery;
        if (options.between_events) options.between_events();
        if (options.progress) options.progress({"thermalize", now, n, counters.events, counters.elastic_collisions});
      }
      if (counters.events >= options.max_events) return StopReason::max_events;
      if (options.interrupt_requested()) {
        return StopReason::interrupted;
      }
      // The earliest event serially, and those after it that are not interior.
      for (;;) {
        const ParticleEventCalendar& queue = queues[earliest_strip()];
        const Entry e = queue.top();
        if (sweep_before(e)) {
          if (const auto stop = sweep()) return *stop;
          break;
        }
        if (e.time == kNever) return StopReason::no_more_events;
        std::uint32_t unguessed = kNone;  // (its cells, which the event itself does not fetch)
        prefetch_for(queue, e, unguessed);
        if (const auto stop = serial_step(e, queue.top_hint())) return *stop;
        if (below_target == 0 || counters.events >= options.max_events) break;
        const Entry& next = earliest();
        if (next.time == kNever || sweep_before(next) || interior(next, holder[next.owner])) break;
      }
      if (below_target == 0 || counters.events >= options.max_events) continue;
      if (const auto stop = round()) return *stop;
    }
    if (options.validate_every != 0) validate_now();
    return StopReason::done;
  }

  // One strip's share of a round.
  void run_lane(Lane& w) {
    ParticleEventCalendar& queue = queues[w.strip];
    std::uint32_t guessed = kNone;  // the runner-up whose data were fetched
    w.own_counters = SimulationCounters{};
    w.own_log.clear();
    w.undo_disks.clear();
    w.undo_best.clear();
    w.undo_cells.clear();
    w.records.clear();
    w.round_reached = 0;
    for (;;) {
      const Entry e = queue.top();
      w.head = e;
      if (e.time == kNever || e.time >= stop_time.load(std::memory_order_relaxed)) return;
      if (w.records.size() == kRoundEvents || !interior(e, w.strip)) {
        double seen = stop_time.load(std::memory_order_relaxed);
        while (e.time < seen && !stop_time.compare_exchange_weak(seen, e.time, std::memory_order_relaxed)) {
        }
        return;
      }
      prefetch_for(queue, e, guessed);
      w.records.push_back({e, gas_counts(w.own_counters), static_cast<std::uint32_t>(w.undo_disks.size()),
                           static_cast<std::uint32_t>(w.undo_best.size()), static_cast<std::uint32_t>(w.undo_cells.size()),
                           static_cast<std::uint32_t>(w.own_log.size()), EventKind::crossing, 0});
      const EventKind kind = process(w, e, queue.top_hint());
      w.records.back().kind = kind;
      w.records.back().reached = static_cast<std::uint8_t>(w.reached);
      w.round_reached += w.reached;
      w.reached = 0;
    }
  }

  // Undoes the events of lane w from its record k on.
  void cut_back(Lane& w, std::size_t k) {
    if (k >= w.records.size()) return;
    const Record from = w.records[k];
    for (std::size_t u = w.undo_disks.size(); u-- > from.disks;) disks[w.undo_disks[u].first] = w.undo_disks[u].second;
    for (std::size_t u = w.undo_best.size(); u-- > from.best;) best[w.undo_best[u].first] = w.undo_best[u].second;
    // Cells after the disks: their slots' paths come from the restored disks.
    for (std::size_t u = w.undo_cells.size(); u-- > from.cells;) {
      const SavedCell& saved = w.undo_cells[u];
      Cell& cell = cells[saved.cell];
      cell.count = saved.count;
      cell.overflow = saved.overflow;
      for (std::uint32_t k = 0; k < saved.count; ++k) cell.set_slot(k, path_of(saved.particle[k]));
    }
    w.undo_disks.resize(from.disks);
    w.undo_best.resize(from.best);
    w.undo_cells.resize(from.cells);
    // Every particle an undone event rescheduled gets its event back. Its event before k
    // was made at a time no later than k's and comes no earlier, and the path and best
    // contact it was made from are restored, so event_of at k's time gives it again: the
    // later of that time and the crossing, or the same best contact.
    w.now = from.key.time;
    for (std::size_t r = k; r < w.records.size(); ++r) {
      const Record& x = w.records[r];
      w.round_reached -= x.reached;
      schedule(w, x.key.owner);
      if (x.kind == EventKind::collision) schedule(w, x.key.partner);
    }
    set_gas_counts(w.own_counters, from.before);
    w.own_log.resize(from.log);
    undone_events += w.records.size() - k;
    w.records.resize(k);
  }

  // The lanes of a round, claimed one at a time by the loop's thread and the helpers (a
  // claim names its round, so that a late helper never takes a lane of the next one).
  void claim_lanes(std::uint64_t round_id) {
    for (;;) {
      std::uint64_t claim = lane_claims.load(std::memory_order_acquire);
      do {
        if ((claim >> 32) != (round_id & 0xffffffffu) || (claim & 0xffffffffu) >= strips) return;
      } while (!lane_claims.compare_exchange_weak(claim, claim + 1, std::memory_order_acq_rel));
      Lane& w = lanes[claim & 0xffffffffu];
      try {
        run_lane(w);
      } catch (...) {
        const std::lock_guard<std::mutex> lock(lane_error_mutex);
        if (!lane_error) lane_error = std::current_exception();
        w.head = Entry{-kNever, 0, 0};  // the round is cut to nothing; the error is rethrown
      }
      lanes_done.fetch_add(1, std::memory_order_release);
    }
  }
  // A helper thread for the run: it waits (spinning) for each round and takes lanes.
  void help() {
    std::uint64_t seen = 0;
    for (;;) {
      std::uint64_t id;
      std::uint32_t turns = 0;
      while ((id = round_started.load(std::memory_order_acquire)) == seen) {
        if (helpers_stop.load(std::memory_order_acquire)) return;
        spin_pause(turns);
      }
      seen = id;
      claim_lanes(id);
    }
  }

  // A round of the strips in parallel; a stop reason when the run ends within it.
  std::optional<StopReason> round() {
    stop_time.store(next_sweep, std::memory_order_relaxed);  // (no lane runs into the next sweep)
    const std::uint64_t id = round_started.load(std::memory_order_relaxed) + 1;
    lanes_done.store(0, std::memory_order_relaxed);
    lane_claims.store((id & 0xffffffffu) << 32, std::memory_order_relaxed);
    round_started.store(id, std::memory_order_release);
    claim_lanes(id);
    for (std::uint32_t turns = 0; lanes_done.load(std::memory_order_acquire) != strips;) spin_pause(turns);
    if (lane_error) {
      std::exception_ptr error = lane_error;
      lane_error = nullptr;
      std::rethrow_exception(error);
    }
    ++rounds;
    // The earliest event any strip stopped at; each strip keeps the events before it.
    Entry cut = lanes[0].head;
    for (const Lane& w : lanes) {
      if (w.head.before(cut)) cut = w.head;
    }
    bool undone = false;
    for (Lane& w : lanes) {
      // A lane's records are in key order (it runs its events in order).
      const auto kept_end = std::partition_point(w.records.begin(), w.records.end(), [&](const Record& r) { return r.key.before(cut); });
      const auto k = static_cast<std::size_t>(kept_end - w.records.begin());
      undone = undone || k < w.records.size();
      cut_back(w, k);
    }
    if (undone) ++undone_rounds;  // a round, however many of its strips were undone
    std::vector<std::size_t>& at = merge_at;
    std::optional<StopReason> stop;
    bool check_motion = false;
    if (!take_kept_whole()) {
      // A stop of the serial loop may fall among the kept events: they are taken in its
      // order (the earliest of the strips' next ones at each step), with its checks, and a
      // stop cuts the round back to it.
      std::vector<std::size_t>& log_at = merge_log_at;
      at.assign(strips, 0);
      log_at.assign(strips, 0);
      std::uint64_t events = counters.events;
      for (;;) {
        const std::uint32_t s = earliest_lane(at);
        if (s == strips) break;
        if (events >= options.max_events) break;  // the serial loop stops before it
        const Record& x = lanes[s].records[at[s]++];
        ++events;
        ++round_events;
        same_time = x.key.time == now ? same_time + 1 : 1;
        now = x.key.time;
        if (x.kind == EventKind::collision) {
          since_contact = 0;
          below_target -= x.reached;
          if (options.log_merges) log.push_back(lanes[s].own_log[log_at[s]++]);
          if (below_target == 0) break;
        }
        if (same_time > same_time_limit()) {  // as serial_step() checks it, before the crossing's checks
          stop = StopReason::stalled;
          break;
        }
        if (x.kind == EventKind::crossing) {
          ++since_contact;
          if (since_contact % kMotionCheckEvery == 0) {
            check_motion = true;
            break;
          }
          if (since_contact > stall_limit()) {
            stop = StopReason::stalled;
            break;
          }
        }
      }
    }
    for (std::uint32_t k = 0; k < strips; ++k) {
      cut_back(lanes[k], at[k]);
      add_gas_counts(counters, lanes[k].own_counters);
    }
    if (check_motion && all_velocities_equal()) stop = StopReason::no_more_events;
    return stop;
  }

  // The events a round kept, taken whole when no stop of the serial loop can fall among
  // them (nearly every round): the same as taking them one by one in the serial order, as
  // round() does otherwise, without walking them in that order. Those checks are the
  // collision target (the kept events bring fewer particles to it than are left), the
  // event limit, and the motion check and the stall limit on the crossings since the last
  // collision (with C crossings kept, the count after each lies in since_contact + 1 ..
  // since_contact + C before the first collision and in 1 .. C after one). Sets `at` to
  // every lane's whole record list; false, changing nothing, when a check might stop.
  bool take_kept_whole() {
    std::uint64_t kept = 0, crossings = 0, reached = 0;
    for (const Lane& w : lanes) {
      kept += w.records.size();
      crossings += w.own_counters.refreshes;  // one a crossing (cross())
      reached += w.round_reached;
    }
    const std::uint64_t stall = stall_limit();
    if (reached >= below_target || counters.events + kept > options.max_events || crossings >= kMotionCheckEvery ||
        (since_contact + crossings) / kMotionCheckEvery != since_contact / kMotionCheckEvery ||
        since_contact + crossings > stall || same_time + kept > same_time_limit()) {
      return false;
    }
    // The serial order's last event and last collision: the latest of the lanes' last ones.
    const Record* last = nullptr;
    const Record* last_collision = nullptr;
    for (const Lane& w : lanes) {
      if (w.records.empty()) continue;
      if (last == nullptr || last->key.before(w.records.back().key)) last = &w.records.back();
      for (auto r = w.records.rbegin(); r != w.records.rend(); ++r) {
        if (r->kind != EventKind::collision) continue;
        if (last_collision == nullptr || last_collision->key.before(r->key)) last_collision = &*r;
        break;
      }
    }
    if (last_collision == nullptr) {
      since_contact += crossings;
    } else {
      since_contact = 0;
      for (const Lane& w : lanes) {
        for (auto r = w.records.rbegin(); r != w.records.rend() && last_collision->key.before(r->key); ++r) {
          since_contact += r->kind == EventKind::crossing ? 1 : 0;
        }
      }
    }
    if (last != nullptr) {
      // Events in a row at the last one's time: all kept ones if time did not move, else
      // those at its time (the last in their lanes: each lane's records are in key order).
      if (last->key.time == now) {
        same_time += kept;
      } else {
        same_time = 0;
        for (const Lane& w : lanes) {
          for (auto r = w.records.rbegin(); r != w.records.rend() && r->key.time == last->key.time; ++r) ++same_time;
        }
      }
      now = last->key.time;
    }
    if (options.log_merges) merge_logs();
    below_target -= reached;
    round_events += kept;
    merge_at.resize(strips);
    for (std::uint32_t k = 0; k < strips; ++k) merge_at[k] = lanes[k].records.size();
    return true;
  }

  // Appends the lanes' collision logs (whole) to the run's in the serial order.
  void merge_logs() {
    std::vector<std::size_t>& at = merge_at;
    std::vector<std::size_t>& log_at = merge_log_at;
    at.assign(strips, 0);
    log_at.assign(strips, 0);
    for (;;) {
      for (std::uint32_t k = 0; k < strips; ++k) {  // each lane at its next collision
        const std::vector<Record>& r = lanes[k].records;
        while (at[k] < r.size() && r[at[k]].kind != EventKind::collision) ++at[k];
      }
      const std::uint32_t s = earliest_lane(at);
      if (s == strips) return;
      ++at[s];
      log.push_back(lanes[s].own_log[log_at[s]++]);
    }
  }

  // The lane whose record at[lane] comes first (strips when every lane is past its last).
  std::uint32_t earliest_lane(const std::vector<std::size_t>& at) const {
    std::uint32_t s = strips;
    for (std::uint32_t k = 0; k < strips; ++k) {
      if (at[k] < lanes[k].records.size() && (s == strips || lanes[k].records[at[k]].key.before(lanes[s].records[at[s]].key))) s = k;
    }
    return s;
  }

  void set_target(std::uint32_t collisions) {
    target = collisions;
    below_target = 0;
    for (const Disk& d : disks) below_target += d.collisions < collisions ? 1 : 0;
  }

  StopReason thermalize(std::uint32_t collisions) override {
    if (first_prediction_pending) {  // (interrupted: made again unless the interrupt stands)
      if (!options.interrupt_requested()) predict_all();
      if (first_prediction_pending) return StopReason::interrupted;
    }
    set_target(collisions);
    return run();
  }

  // --- checks --------------------------------------------------------------------------

  void validate() const override {
    if (first_prediction_pending) throw std::logic_error("validate before the first prediction is whole");
    for (const ParticleEventCalendar& q : queues) q.validate();
    std::size_t listed = 0;
    for (std::uint32_t c = 0; c < cells.size(); ++c) {
      if (cells[c].count > kSlots || (cells[c].overflow != kNone && cells[c].count < kSlots)) {
        throw std::logic_error("cell slots broken");
      }
      for_each_in_cell(cells[c], [&](const Path& b) {
        if (b.particle >= n) throw std::logic_error("an unknown particle in a cell");
        const Path own = path_of(b.particle);
        if (disks[b.particle].cell != c) throw std::logic_error("particle listed in the wrong cell");
        if (b.anchor != own.anchor || b.velocity != own.velocity || b.anchor_time != own.anchor_time ||
            b.collisions != own.collisions) {
          throw std::logic_error("a cell's copy of a path is out of date");
        }
        if (++listed > n) throw std::logic_error("cells list a particle twice");
      });
    }
    if (listed != n) throw std::logic_error("a particle is missing from the cells");
    const double slack = 1e-9 * std::max(1.0, box);
    std::vector<Entry> pending = queues[0].events();
    if (strips > 1) {
      for (std::uint32_t p = 0; p < n; ++p) {
        if (holder[p] != strip_of(p)) throw std::logic_error("particle " + std::to_string(p) + " held by another strip");
      }
      for (std::uint32_t s = 1; s < strips; ++s) {
        const std::vector<Entry> own = queues[s].events();
        for (std::uint32_t p = 0; p < n; ++p) {
          const Entry& none = holder[p] == s ? pending[p] : own[p];
          if (std::isfinite(none.time) || none.partner != kNone) {
            throw std::logic_error("particle " + std::to_string(p) + " has an event in a strip that does not hold it");
          }
          if (holder[p] == s) pending[p] = own[p];
        }
      }
    }
    double next_event = kNever;
    for (const Entry& e : pending) next_event = std::min(next_event, e.time);
    for (std::uint32_t p = 0; p < n; ++p) {
      const Disk& d = disks[p];
      const Vec2 x = position_at(d, now);
      const double reach = margin + slack;
      if (x.x() < d.ix * cell_side - reach || x.x() > (d.ix + 1) * cell_side + reach ||
          x.y() < d.iy * cell_side - reach || x.y() > (d.iy + 1) * cell_side + reach) {
        throw std::logic_error("particle " + std::to_string(p) + " outside its cell and margin");
      }
      if (d.cell != cell_index(d.ix, d.iy)) throw std::logic_error("cell index and cell coordinates disagree");
      const Entry& e = pending[p];
      if (e.time < now) throw std::logic_error("an event lies in the past");
      if (!best[p].consistent(n)) throw std::logic_error("particle " + std::to_string(p) + " has a malformed runner-up contact");
      // Its event is what event_of() makes of it now (a sweep that kept an event kept the
      // right one).
      const Entry due = event_of(now, p);
      if (e.time != due.time || e.partner != due.partner) {
        throw std::logic_error("particle " + std::to_string(p) + " has an event other than its best contact or crossing");
      }
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        for (std::int64_t dx = -1; dx <= 1; ++dx) {
          for_each_in_cell(cells[cell_index(d.ix + dx, d.iy + dy)], [&](const Path& b) {
            const std::uint32_t q = b.particle;
            if (q <= p) return;
            const Vec2 nearest_r = minimum_image(Vec2(position_at(disks[q], now) - x), box);
            if (nearest_r.squaredNorm() < 1.0 - 1e-9) {
              throw std::logic_error("particles " + std::to_string(p) + " and " + std::to_string(q) + " overlap");
            }
            // What the top of this file says (times less round-off: a contact time found at
            // another time may differ in its last bits): in their neighbouring-cell image, q
            // lying (dx, dy) cells from p, they touch no earlier than the first of their best
            // contacts, stale or not; in the nearest image (another one only in a box of five
            // cells a side, see contact()), not before the next event or the next sweep,
            // whichever comes first (it takes steps to list them as neighbours there).
            const auto off = [&](std::int64_t own, std::int64_t step, std::int64_t theirs) {
              return static_cast<double>((own + step - theirs) / m) * box;  // (a multiple of m)
            };
            const Vec2 r = Vec2(position_at(disks[q], now) - x) +
                           Vec2(off(d.ix, dx, disks[q].ix), off(d.iy, dy, disks[q].iy));
            const double bound = std::min(best[p].time, best[q].time);
            const double touch = contact_in(now, p, r, b);
            if (touch < bound - 1e-9 * (1.0 + std::abs(touch))) {
              throw std::logic_error("particles " + std::to_string(p) + " and " + std::to_string(q) +
                                     " touch before their best contacts");
            }
            const double nearest_touch = contact(now, p, x, b);
            if (nearest_touch < std::min(next_event, next_sweep) - 1e-9 * (1.0 + std::abs(nearest_touch))) {
              throw std::logic_error("particles " + std::to_string(p) + " and " + std::to_string(q) +
                                     " touch before the next event");
            }
          });
        }
      }
    }
  }

  void validate_now() const {
    try {
      validate();
    } catch (const std::logic_error& e) {
      char where[160];
      std::snprintf(where, sizeof where, "after event %llu at time %.17g (elastic gas): ",
                    static_cast<unsigned long long>(counters.events), now);
      throw std::logic_error(where + std::string(e.what()));
    }
  }

  // --- state ---------------------------------------------------------------------------

  ParticleState state() const override {
    ParticleState s;
    s.box_size = box;
    s.position.resize(n);
    s.velocity.resize(n);
    for (std::uint32_t p = 0; p < n; ++p) {
      s.position[id_of[p]] = wrap(position_at(disks[p], now), box);
      s.velocity[id_of[p]] = disks[p].velocity;
    }
    return s;
  }

  void save(ArchiveWriter& out) const override {
    out.value(box);
    out.value<std::uint64_t>(n);
    out.value(now);
    out.value(target);
    out.value(counters);
    out.value(since_contact);
    out.value(same_time);
    out.value(sweep_every);
    out.value(next_sweep);
    out.value<std::uint8_t>(options.log_merges ? 1 : 0);
    out.vector(disks);
    out.vector(best);
    out.vector(log);
    out.vector(id_of);
    out.value(first_prediction_pending);
  }

  // The rest of a saved gas, after its box and particle count (which chose the cells).
  static std::unique_ptr<ElasticGas::CellGas> load(ArchiveReader& in, SimulationOptions options, double box,
                                                   std::uint64_t particles, std::int64_t cells) {
    ParticleState shape;
    shape.box_size = box;
    shape.position.assign(particles, Vec2::Zero());
    shape.velocity.assign(particles, Vec2::Zero());
    const double now = in.value<double>();
    if (!(std::isfinite(now) && now >= 0.0)) throw ArchiveError("elastic gas: malformed time");
    const auto target = in.value<std::uint32_t>();
    const auto counters = in.value<SimulationCounters>();
    const auto since_contact = in.value<std::uint64_t>();
    const auto same_time = in.value<std::uint64_t>();
    const auto sweep_every = in.value<double>();
    const auto next_sweep = in.value<double>();
    options.log_merges = in.value<std::uint8_t>() != 0;
    auto gas = std::make_unique<CellGasOf>(shape, std::move(options), cells);
    shape = ParticleState{};  // (32 bytes a particle, not needed past the gas's sizes)
    // Sweeps as a run keeps them: none (the crowded gas, no margin or no motion), or every
    // positive interval with the next one not yet run.
    const bool sweeps = next_sweep != kNever;
    if (sweeps != (kSlots > 2 && gas->margin > 0.0 && sweep_every > 0.0) || !(sweep_every >= 0.0 && sweep_every < kNever) ||
        (kSlots <= 2 && sweep_every != 0.0) ||
        (sweeps && !(next_sweep >= now && next_sweep < kNever))) {
      throw ArchiveError("elastic gas: malformed sweep times");
    }
    gas->sweep_every = sweep_every;
    gas->next_sweep = next_sweep;
    gas->now = now;
    gas->counters = counters;
    gas->since_contact = since_contact;
    gas->same_time = same_time;
    // Read into the gas's own arrays (a second array of disks beside them raised a resumed
    // N = 10^6 run's peak by 64 MB).
    std::vector<Disk>& disks = gas->disks;
    in.vector(disks);
    in.vector(gas->best);
    in.vector(gas->log);
    in.vector(gas->id_of);
    in.value(gas->first_prediction_pending);
    if (disks.size() != particles || gas->best.size() != particles || gas->id_of.size() != particles) {
      throw ArchiveError("elastic gas: wrong particle count");
    }
    std::vector<bool> seen(particles, false);
    for (const std::uint32_t id : gas->id_of) {
      if (id >= particles || seen[id]) throw ArchiveError("elastic gas: malformed particle order");
      seen[id] = true;
    }
    for (std::uint32_t p = 0; p < particles; ++p) {
      Disk& d = disks[p];
      const BestContact& b = gas->best[p];
      // The saved index is not trusted: it follows from the cell coordinates, and states saved
      // before the cells were stored in tiles (same format otherwise) index them row by row.
      d.cell = gas->cell_index(d.ix, d.iy);
      // What the paths are made of, as a run keeps it: an anchor in the box at a time from 0 to
      // now, and a speed the engine supports (a huge anchor time once hung nearest()).
      const bool in_box = d.anchor.x() >= 0.0 && d.anchor.x() < box && d.anchor.y() >= 0.0 && d.anchor.y() < box;
      if (!(d.anchor_time >= 0.0 && d.anchor_time <= now) || !in_box ||
          !supported_speed_component(d.velocity.x()) || !supported_speed_component(d.velocity.y()) ||
          (d.last_partner != kNone && d.last_partner >= particles) || (b.partner != kNone && b.partner >= particles) ||
          !b.consistent(particles)) {
        throw ArchiveError("elastic gas: malformed particle record");
      }
    }
    // The order within a cell's list never matters: contacts are compared under a total order.
    gas->relink_all();
    gas->rebuild_queue();
    gas->set_target(target);
    return gas;
  }

  SimulationOptions options;
  double box;
  double half_box;
  bool four_lanes;  // candidates through may_touch_four_cells() (on AVX), else may_touch()
  bool eight_lanes;  // through may_touch_eight_cells() instead, and sweeps through sweep_movers8() (on AVX-512)
  std::uint32_t n;
  std::int64_t m;  // cells per axis
  std::int64_t tiles;  // tiles of kTile x kTile cells per axis (the last ones partly outside the box)
  double cell_side;
  // 1 / cell_side: a coordinate's cell by a product, not a division (whose latency the cells
  // read next waited for, a few times an event); a coordinate within an ulp or two of a
  // cell's side may fall in either cell, as with a quotient's rounding (a disk runs a margin
  // past its cell, or crosses at once).
  double per_cell_side;
  // How far a disk may run past its cell's sides before it is listed in the next cell (0: it
  // is listed there when it crosses; the crowded gas), the time between sweeps and the next
  // sweep's time (kNever: no sweeps).
  double margin = 0.0;
  double sweep_every = 0.0;
  double next_sweep = kNever;
  double now = 0.0;
  std::vector<Disk> disks;
  std::vector<Cell> cells;
  std::vector<BestContact> best;
  std::vector<std::uint32_t> id_of;     // the input id of the particle stored at each index
  // Strips (strips == 1: the serial loop alone): each holds the particles of its rows, and
  // their events in its own calendar.
  std::uint32_t strips = 1;
  std::vector<ParticleEventCalendar> queues;
  std::vector<std::uint32_t> column_parts, row_parts;  // see tabulate_parts()
  std::uint64_t part_count = 0;  // their size (kept apart: a lookup's bound without the vector's end)
  std::vector<std::uint8_t> strip_of_row, row_kind;  // per row of cells
  std::vector<std::uint8_t> holder;                  // per particle: the strip whose calendar has its event
  std::vector<Lane> lanes;
  Lane serial;
  std::atomic<double> stop_time{kNever};
  std::vector<std::size_t> merge_at, merge_log_at;  // scratch of round()
  // Scratch of sweep(): the disks and overflow lists of the tiles scanned and not yet swept.
  std::array<std::vector<std::uint32_t>, kSweepLag + 1> sweep_found, sweep_overflows;
  std::atomic<std::uint64_t> round_started{0};
  std::atomic<std::uint64_t> lane_claims{0};  // (round << 32) + lanes claimed
  std::atomic<std::uint32_t> lanes_done{0};
  std::atomic<bool> helpers_stop{false};
  std::mutex lane_error_mutex;
  std::exception_ptr lane_error;
  // The stall checks' counts, kept from one thermalize() call to the next and saved, so that
  // a resumed run stops where the run without a break does: crossings since the last
  // collision, and events in a row at the time `now`.
  std::uint64_t since_contact = 0;
  std::uint64_t same_time = 0;
  // predict_all() was interrupted (see there): the best contacts and the calendar are not
  // whole.
  bool first_prediction_pending = false;
  std::uint64_t rounds = 0, undone_rounds = 0, round_events = 0, undone_events = 0;
  ElasticGas::StripRuns strip_runs() const override { return {strips, rounds, undone_rounds, round_events, undone_events}; }
  std::uint64_t crossings_since_collision() const override { return since_contact; }
  SimulationCounters counters;
  std::vector<MergeRecord> log;
  std::uint32_t target = 0;
  std::size_t below_target = 0;

  double time() const override { return now; }
  std::uint32_t particle_count() const override { return n; }
  void release_predictions() override {
    for (ParticleEventCalendar& q : queues) q = ParticleEventCalendar{};
    lanes.clear();
    free_storage(cells);
    free_storage(best);
  }
  const SimulationCounters& counters_so_far() const override { return counters; }
  double kinetic_energy() const override {
    double sum = 0.0;
    for (const Disk& d : disks) sum += 0.5 * d.velocity.squaredNorm();
    return sum;
  }
  const std::vector<MergeRecord>& collision_log() const override { return log; }
  std::uint32_t filter_lanes() const override { return eight_lanes ? 8 : four_lanes ? 4 : 2; }
};

// The gas for a box and particle count: from kDenseFraction on, in two-slot cells.
std::unique_ptr<ElasticGas::CellGas> make_cell_gas(const ParticleState& initial, SimulationOptions options,
                                                   std::int64_t cells) {
  if (is_dense(initial.box_size, initial.size())) return std::make_unique<CellGasOf<2>>(initial, std::move(options), cells);
  return std::make_unique<CellGasOf<5>>(initial, std::move(options), cells);
}

std::unique_ptr<ElasticGas::CellGas> load_cell_gas(ArchiveReader& in, SimulationOptions options) {
  const auto box = in.value<double>();
  const auto particles = in.value<std::uint64_t>();
  const std::int64_t cells = cells_per_axis_for(box, particles);
  if (cells == 0 || particles > UINT32_MAX - 1) throw ArchiveError("elastic gas: box and particle count do not fit a cell list");
  // Every particle takes dozens of bytes: a count the bytes cannot hold is refused before
  // anything is sized by it (a flipped byte asked for 68 GB).
  if (particles > in.bytes_left()) throw ArchiveError("truncated (fewer bytes than particles)");
  if (is_dense(box, particles)) return CellGasOf<2>::load(in, std::move(options), box, particles, cells);
  return CellGasOf<5>::load(in, std::move(options), box, particles, cells);
}

}  // namespace

// --- the public face ---------------------------------------------------------------------

ElasticGas::ElasticGas(ParticleState initial, SimulationOptions options) {
  if (initial.size() == 0) throw std::invalid_argument("an elastic gas needs at least one particle");
  if (initial.size() >= UINT32_MAX) throw std::invalid_argument("ElasticGas: too many particles");
  require_supported(initial);
  require_supported(options);
  const std::int64_t cells = cells_per_axis_for(initial.box_size, initial.size());
  if (cells == 0) {
    general_ = std::make_unique<Simulation>(std::move(initial), CollisionRule::elastic, std::move(options));
    return;
  }
  cells_ = make_cell_gas(initial, std::move(options), cells);
  initial = ParticleState{};  // the disks hold it now
  cells_->predict_all();
}

ElasticGas::~ElasticGas() = default;

StopReason ElasticGas::thermalize(std::uint32_t collisions) {
  require_whole("thermalize");
  return cells_ ? cells_->thermalize(collisions) : general_->thermalize(collisions);
}

double ElasticGas::time() const { return cells_ ? cells_->time() : general_->time(); }
std::size_t ElasticGas::particle_count() const { return cells_ ? cells_->particle_count() : general_->particle_count(); }
ParticleState ElasticGas::state() const { return cells_ ? cells_->state() : general_->state(); }

ParticleState ElasticGas::take_state() {
  require_whole("take_state");
  if (!cells_) {
    spent_ = true;
    general_->release_predictions();
    return general_->state();
  }
  // Only the disks and the input ids make the state.
  cells_->release_predictions();
  spent_ = true;
  return cells_->state();
}

void ElasticGas::require_whole(const char* what) const {
  if (spent_) throw std::logic_error(std::string("ElasticGas::") + what + " after take_state()");
}
const SimulationCounters& ElasticGas::counters() const { return cells_ ? cells_->counters_so_far() : general_->counters(); }
double ElasticGas::parallel_seconds() const { return cells_ ? 0.0 : general_->parallel_seconds(); }
ElasticGas::StripRuns ElasticGas::strip_runs() const { return cells_ ? cells_->strip_runs() : StripRuns{}; }
std::uint64_t ElasticGas::crossings_since_collision() const { return cells_ ? cells_->crossings_since_collision() : 0; }
bool ElasticGas::uses_cell_list() const { return cells_ != nullptr; }

double ElasticGas::kinetic_energy() const {
  return cells_ ? cells_->kinetic_energy() : general_->kinetic_energy();
}

std::uint32_t ElasticGas::filter_lanes() const { return cells_ ? cells_->filter_lanes() : 0; }

const std::vector<MergeRecord>& ElasticGas::collisions() const {
  static const std::vector<MergeRecord> none;
  return cells_ ? cells_->collision_log() : none;
}

void ElasticGas::validate() const {
  require_whole("validate");
  if (cells_) {
    cells_->validate();
  } else {
    general_->validate();
  }
}

std::string ElasticGas::save() const {
  ArchiveWriter out;
  save(out);
  return out.bytes();
}

void ElasticGas::save(ArchiveWriter& out) const {
  require_whole("save");
  out.value(kFormat);
  if (cells_) {
    out.value(kCellListTag);
    cells_->save(out);
    return;
  }
  out.value(kGeneralTag);
  // As out.string(general_->save()) writes it, without the copy.
  ArchiveWriter count = ArchiveWriter::counter();
  general_->save(count);
  out.value(count.size());
  general_->save(out);
}

std::unique_ptr<ElasticGas> ElasticGas::load(std::string_view bytes, SimulationOptions options) {
  ArchiveReader in(bytes);
  return load(in, std::move(options));
}

std::unique_ptr<ElasticGas> ElasticGas::load(ArchiveReader& in, SimulationOptions options) {
  const auto format = in.value<std::uint32_t>();
  if (format >= 0x47415332 && format <= 0x47415337) {
    const char name[5] = {'G', 'A', 'S', static_cast<char>(format & 0xff), '\0'};
    throw ArchiveError(std::string("elastic-gas state of an earlier format (") + name + "); this build reads GAS8");
  }
  if (format != kFormat) throw ArchiveError("not an elastic-gas state (wrong format tag)");
  const auto tag = in.value<std::uint8_t>();
  std::unique_ptr<ElasticGas> gas(new ElasticGas());
  if (tag == kCellListTag) {
    gas->cells_ = load_cell_gas(in, std::move(options));
  } else if (tag == kGeneralTag) {
    const std::string general = in.string();
    gas->general_ = Simulation::load(general, std::move(options));
  } else {
    throw ArchiveError("unknown elastic-gas engine tag");
  }
  if (!in.at_end()) throw ArchiveError("trailing bytes after the elastic-gas state");
  return gas;
}

}  // namespace fractal
