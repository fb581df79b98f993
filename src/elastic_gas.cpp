// The hard-disk gas of the elastic phase. Why it is exact: for every two particles in
// neighbouring cells, their contact time is no earlier than the best contact one of them
// holds (its own event comes no later than that). A collision re-predicts both particles
// over their whole 3x3 neighbourhood; a crossing predicts the crossing particle against the
// row or column of cells it newly neighbours and keeps its best contact if that is still
// valid (its partner has not collided since), otherwise it re-predicts over the whole
// neighbourhood; a best contact found stale when it comes due is re-predicted the same way.
// Disks in cells that are not neighbours are more than one cell side (> 1) apart.
#include "fractal/elastic_gas.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <numbers>
#include <stdexcept>

#include "fractal/archive.hpp"
#include "fractal/contact_time.hpp"
#include "fractal/particle_event_calendar.hpp"
#include "fractal/release_pages.hpp"
#include "fractal/vec.hpp"

namespace fractal {

namespace {

using Entry = ParticleEvent;
constexpr std::uint32_t kNone = ParticleEvent::kNoPartner;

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

// Cells per side of a tile of the cell array (see cell_index).
constexpr std::uint32_t kTile = 4;

constexpr std::uint64_t kProgressEvery = 4096;
constexpr std::uint64_t kMotionCheckEvery = 65536;
constexpr std::uint64_t kStallEventsBase = 1'000'000;
constexpr std::uint64_t kStallEventsPerParticle = 1000;
// "GAS2": SimulationCounters (saved whole) gained dropped_stale_events.
// "GAS3": the cells depend on the packing fraction (two-slot cells of one spacing from
// kDenseFraction on), a "GAS2" state's disks name cells of the old layout; and
// SimulationCounters gained near_lists_built and near_list_pairs.
constexpr std::uint32_t kFormat = 0x47415333;
constexpr std::uint8_t kCellListTag = 1, kGeneralTag = 2;

// One particle, 64 bytes (one cache line): its straight path since its last collision and
// its place in the cell list. ix, iy count cells along the path from the anchor's own frame
// (they run past the box edges; the cell index wraps them).
struct Disk {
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
// path changes (collide).
template <std::uint32_t Slots>
struct alignas(64) CellOf {
  std::uint32_t count = 0;     // slots in use
  std::uint32_t overflow = kNone;  // first particle beyond the slots
  Path slot[Slots];
};
static_assert(sizeof(CellOf<5>) == 256);
static_assert(sizeof(CellOf<2>) == 128);

// The first contact a particle has found since its last collision (partner kNone: none).
struct BestContact {
  double time;
  std::uint32_t partner;
  std::uint32_t partner_collisions;  // the partner's collision count when it was found
};

bool is_dense(double box, std::size_t particles) {
  return static_cast<double>(particles) * std::numbers::pi / 4.0 >= kDenseFraction * box * box;
}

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
};

namespace {

template <std::uint32_t kSlots>
struct CellGasOf final : ElasticGas::CellGas {
  using Cell = CellOf<kSlots>;

  CellGasOf(const ParticleState& initial, SimulationOptions opts, std::int64_t cells_per_axis)
      : options(std::move(opts)),
        box(initial.box_size),
        half_box(0.5 * initial.box_size),
        n(static_cast<std::uint32_t>(initial.size())),
        m(cells_per_axis),
        tiles((cells_per_axis + kTile - 1) / kTile),
        cell_side(box / static_cast<double>(cells_per_axis)),
        disks(n),
        cells(static_cast<std::size_t>(tiles * tiles * kTile * kTile)),
        best(n, BestContact{kNever, kNone, 0}),
        id_of(n) {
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
      link(k);
    }
  }

  // --- cells ---------------------------------------------------------------------------

  std::int32_t cell_coordinate(double x) const {
    const auto c = static_cast<std::int64_t>(std::floor(x / cell_side));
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
  std::uint32_t cell_index(std::int64_t cx, std::int64_t cy) const { return row_part(wrapped(cy)) + column_part(wrapped(cx)); }
  // The 3x3 cells around a particle's cell, row by row (three columns and three rows
  // wrapped, not nine cells).
  void neighbourhood_of(const Disk& d, std::uint32_t (&near)[9]) const {
    std::uint32_t column[3], row[3];
    for (std::int64_t k = 0; k < 3; ++k) {
      column[k] = column_part(wrapped(d.ix + k - 1));
      row[k] = row_part(wrapped(d.iy + k - 1));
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
  void link(std::uint32_t p) {
    Disk& d = disks[p];
    Cell& c = cells[d.cell];
    if (c.count < kSlots) {
      c.slot[c.count++] = path_of(p);
    } else {
      d.next = c.overflow;
      c.overflow = p;
    }
  }
  void unlink(std::uint32_t p) {
    Cell& c = cells[disks[p].cell];
    for (std::uint32_t s = 0; s < c.count; ++s) {
      if (c.slot[s].particle != p) continue;
      c.slot[s] = c.slot[--c.count];
      if (c.overflow != kNone) {  // the first particle beyond the slots takes the free one
        const std::uint32_t q = c.overflow;
        c.overflow = disks[q].next;
        c.slot[c.count++] = path_of(q);
      }
      return;
    }
    std::uint32_t* at = &c.overflow;
    while (*at != p) at = &disks[*at].next;
    *at = disks[p].next;
  }
  // After p's path changed: its slot copy (none when it is beyond the slots).
  void copy_path(std::uint32_t p) {
    Cell& c = cells[disks[p].cell];
    for (std::uint32_t s = 0; s < c.count; ++s) {
      if (c.slot[s].particle == p) {
        c.slot[s] = path_of(p);
        return;
      }
    }
  }
  // Calls f(path) for every particle of cell c.
  template <class F>
  void for_each_in_cell(const Cell& c, F&& f) const {
    for (std::uint32_t s = 0; s < c.count; ++s) f(c.slot[s]);
    for (std::uint32_t q = c.overflow; q != kNone; q = disks[q].next) f(path_of(q));
  }

  // --- paths ---------------------------------------------------------------------------

  Vec2 position_at(const Disk& d, double t) const { return d.anchor + d.velocity * (t - d.anchor_time); }

  // Times at which the path leaves its cell through a vertical / horizontal side.
  double crossing_x(const Disk& d) const {
    if (d.velocity.x() > 0.0) return d.anchor_time + ((d.ix + 1) * cell_side - d.anchor.x()) / d.velocity.x();
    if (d.velocity.x() < 0.0) return d.anchor_time + (d.ix * cell_side - d.anchor.x()) / d.velocity.x();
    return kNever;
  }
  double crossing_y(const Disk& d) const {
    if (d.velocity.y() > 0.0) return d.anchor_time + ((d.iy + 1) * cell_side - d.anchor.y()) / d.velocity.y();
    if (d.velocity.y() < 0.0) return d.anchor_time + (d.iy * cell_side - d.anchor.y()) / d.velocity.y();
    return kNever;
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
  // nearest image (their neighbouring-cell image). Two particles that have just collided with
  // each other and still touch are receding, whatever the round-off in their relative
  // velocity says.
  double contact(std::uint32_t i, const Vec2& x, const Path& b) const {
    const Disk& a = disks[i];
    const Vec2 d = (b.anchor + b.velocity * (now - b.anchor_time)) - x;
    const Vec2 r(nearest(d.x()), nearest(d.y()));
    const double tau = contact_time(r, Vec2(b.velocity - a.velocity));
    if (tau == kNever) return kNever;
    if (tau == 0.0 && a.last_partner == b.particle && disks[b.particle].last_partner == i) return kNever;
    return now + tau;
  }

  // A best contact still bounds every contact with the particles it was chosen among when
  // its partner has not collided since (none found is a valid bound too: never).
  bool valid(const BestContact& c) const {
    return c.partner == kNone || disks[c.partner].collisions == c.partner_collisions;
  }

  // --- prediction ----------------------------------------------------------------------

  // Offers every particle of the given cells to i's best contact. The cells' blocks (the
  // lines that hold the count and the first three slots) are fetched together before any is
  // read: at N = 10^6 each is a DRAM access. kListsSelf: the cells include i's own, so that
  // i itself is listed and skipped (the row beyond a crossing never does).
  template <bool kListsSelf, std::size_t kCells>
  void offer_cells(std::uint32_t i, const Vec2& x, const std::uint32_t (&near)[kCells], BestContact& found) {
    for (std::size_t k = 0; k < kCells; ++k) prefetch_cell(near[k]);
    std::uint64_t candidates = 0;
    for (std::size_t k = 0; k < kCells; ++k) {
      for_each_in_cell(cells[near[k]], [&](const Path& b) {
        if (kListsSelf && b.particle == i) return;
        ++candidates;
        const double t = contact(i, x, b);
        if (t == kNever) return;
        if (Entry{t, i, b.particle}.before(Entry{found.time, i, found.partner})) found = {t, b.particle, b.collisions};
      });
    }
    counters.candidate_pairs += candidates;
  }

  // i against its whole 3x3 neighbourhood.
  void predict_neighbourhood(std::uint32_t i) {
    ++counters.predictions;
    const Disk& d = disks[i];
    const Vec2 x = position_at(d, now);
    BestContact found{kNever, kNone, 0};
    std::uint32_t near[9];
    neighbourhood_of(d, near);
    offer_cells<true>(i, x, near, found);
    best[i] = found;
  }

  // After i stepped into a new cell: the three cells it newly neighbours (beyond), on top
  // of a still valid best contact.
  void predict_entered(std::uint32_t i, const std::uint32_t (&beyond)[3]) {
    if (!valid(best[i])) {
      predict_neighbourhood(i);
      return;
    }
    ++counters.predictions;
    const Vec2 x = position_at(disks[i], now);
    BestContact found = best[i];
    offer_cells<false>(i, x, beyond, found);
    best[i] = found;
  }

  // i's event: its best contact or its next crossing, whichever comes first.
  Entry event_of(std::uint32_t i) const {
    const Disk& d = disks[i];
    const Entry crossing{std::max(now, std::min(crossing_x(d), crossing_y(d))), i, kNone};
    const Entry contact_event{best[i].time, i, best[i].partner};
    return best[i].partner != kNone && contact_event.before(crossing) ? contact_event : crossing;
  }

  void predict_all() override {
    for (std::uint32_t p = 0; p < n; ++p) predict_neighbourhood(p);
    rebuild_queue();
  }

  // Every particle's event from its best contact and its cell: the queue after the
  // predictions or a load.
  void rebuild_queue() {
    queue.assign(n, [this](std::uint32_t p) { return event_of(p); });
  }

  // Cells rebuilt from the particles' cells: in each cell, particles in index order.
  void relink_all() {
    std::fill(cells.begin(), cells.end(), Cell{});
    for (std::uint32_t p = 0; p < n; ++p) link(p);
  }

  // --- events --------------------------------------------------------------------------

  void cross(std::uint32_t i) {
    ++counters.refreshes;
    if (best[i].partner != kNone) __builtin_prefetch(&disks[best[i].partner]);  // valid() reads it
    Disk& d = disks[i];
    const bool along_x = crossing_x(d) <= crossing_y(d);
    const int step = (along_x ? d.velocity.x() : d.velocity.y()) > 0.0 ? 1 : -1;
    const std::int32_t ix = along_x ? d.ix + step : d.ix, iy = along_x ? d.iy : d.iy + step;
    const std::uint32_t entered = cell_index(ix, iy);
    std::uint32_t beyond[3];  // the row of cells past the one it enters
    for (std::int64_t k = -1; k <= 1; ++k) {
      beyond[k + 1] = along_x ? cell_index(ix + step, iy + k) : cell_index(ix + k, iy + step);
    }
    // The five cells this crossing reads, fetched together: read one after another (the one
    // it leaves, the one it enters, the row beyond) they were three DRAM round trips.
    prefetch_cell(d.cell);
    prefetch_cell(entered);
    for (const std::uint32_t c : beyond) prefetch_cell(c);
    unlink(i);
    d.ix = ix;
    d.iy = iy;
    d.cell = entered;
    link(i);
    predict_entered(i, beyond);
    queue.update(event_of(i), d.cell);
  }

  // Moves a particle's anchor to now (wrapped); its cell is recomputed from the new anchor.
  void anchor(std::uint32_t p) {
    Disk& d = disks[p];
    d.anchor = wrap(position_at(d, now), box);
    d.anchor_time = now;
    const std::uint32_t old_cell = d.cell;
    place_in_cell(p);
    if (d.cell != old_cell) {
      const std::uint32_t new_cell = d.cell;
      d.cell = old_cell;
      unlink(p);
      d.cell = new_cell;
      link(p);
    }
  }

  void collide(std::uint32_t i, std::uint32_t j) {
    // Both neighbourhoods, fetched together before the first is read (the cells' copies of
    // the paths are rewritten below, then both particles are predicted over them).
    prefetch_neighbourhoods(i, j);
    anchor(i);
    anchor(j);
    Disk& a = disks[i];
    Disk& b = disks[j];
    const Vec2 d = minimum_image(Vec2(b.anchor - a.anchor), box);
    const Vec2 normal = d / d.norm();
    const Vec2 delta = (a.velocity - b.velocity).dot(normal) * normal;
    a.velocity -= delta;
    b.velocity += delta;
    ++counters.elastic_collisions;
    for (Disk* x : {&a, &b}) {
      if (++x->collisions == target) --below_target;
    }
    a.last_partner = j;
    b.last_partner = i;
    copy_path(i);
    copy_path(j);
    if (options.log_merges) log.push_back({now, std::min(id_of[i], id_of[j]), std::max(id_of[i], id_of[j]), 2});
    predict_neighbourhood(i);
    predict_neighbourhood(j);
    queue.update(event_of(i), a.cell);
    queue.update(event_of(j), b.cell);
  }

  bool all_velocities_equal() const {
    for (const Disk& d : disks) {
      if (d.velocity != disks.front().velocity) return false;
    }
    return true;
  }

  // A cell's count and first slots (the lines a prediction reads first: the count and three
  // slots of a five-slot cell, the whole of a two-slot one).
  void prefetch_cell(std::uint32_t c) const {
    const char* block = reinterpret_cast<const char*>(&cells[c]);
    for (std::size_t line = 0; line < std::min<std::size_t>(sizeof(Cell), 192); line += 64) {
      __builtin_prefetch(block + line);
    }
  }
  // The cell an event's hint names: the cell its owner was in when the event was made,
  // which a crossing leaves (any value is safe: a prefetch reads nothing).
  void prefetch_hinted_cell(std::uint32_t hint) const {
    if (hint < cells.size()) __builtin_prefetch(&cells[hint]);
  }
  // The union of two neighbourhoods (two colliding particles' share four to six cells):
  // fetched once, so that a collision asks for 12 to 14 cells' lines instead of 18.
  void prefetch_neighbourhoods(std::uint32_t p, std::uint32_t q) const {
    std::uint32_t near_p[9], near_q[9];
    neighbourhood_of(disks[p], near_p);
    neighbourhood_of(disks[q], near_q);
    for (const std::uint32_t c : near_p) prefetch_cell(c);
    for (const std::uint32_t c : near_q) {
      if (std::find(std::begin(near_p), std::end(near_p), c) == std::end(near_p)) prefetch_cell(c);
    }
  }

  StopReason run() {
    std::uint64_t since_contact = 0;
    std::uint64_t validated_at = counters.events;
    while (below_target > 0) {
      if (options.validate_every != 0 && counters.events - validated_at >= options.validate_every) {
        validate_now();
        validated_at = counters.events;
      }
      if (options.between_events && counters.events % kProgressEvery == 0) options.between_events();
      if (counters.events >= options.max_events) return StopReason::max_events;
      if (options.interrupt != nullptr && options.interrupt->load(std::memory_order_relaxed)) {
        return StopReason::interrupted;
      }
      const Entry e = queue.top();
      if (e.time == kNever) return StopReason::no_more_events;
      // What this event reads first, fetched together (each a DRAM access at N = 10^6), and
      // what the next event most likely reads, fetched while this one is processed.
      __builtin_prefetch(&best[e.owner]);
      prefetch_hinted_cell(queue.top_hint());  // when the runner-up guess before was wrong
      if (e.partner != kNone) __builtin_prefetch(&disks[e.partner]);
      if (const Entry* next = queue.runner_up()) {
        __builtin_prefetch(&disks[next->owner]);
        __builtin_prefetch(&best[next->owner]);
        prefetch_hinted_cell(queue.runner_up_hint());
      }
      ++counters.events;
      if (options.progress && counters.events % kProgressEvery == 0) {
        options.progress({"thermalize", e.time, n, counters.events, counters.elastic_collisions});
      }
      now = e.time;
      if (e.partner == kNone) {
        cross(e.owner);
        if (++since_contact % kMotionCheckEvery == 0 && all_velocities_equal()) return StopReason::no_more_events;
        if (since_contact > kStallEventsBase + kStallEventsPerParticle * n) return StopReason::stalled;
        continue;
      }
      if (disks[e.partner].collisions != best[e.owner].partner_collisions) {
        ++counters.stale_events;
        predict_neighbourhood(e.owner);
        queue.update(event_of(e.owner), disks[e.owner].cell);
        continue;
      }
      since_contact = 0;
      collide(e.owner, e.partner);
    }
    if (options.validate_every != 0) validate_now();
    return StopReason::done;
  }

  void set_target(std::uint32_t collisions) {
    target = collisions;
    below_target = 0;
    for (const Disk& d : disks) below_target += d.collisions < collisions ? 1 : 0;
  }

  StopReason thermalize(std::uint32_t collisions) override {
    set_target(collisions);
    return run();
  }

  // --- checks --------------------------------------------------------------------------

  void validate() const override {
    queue.validate();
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
    const std::vector<Entry> pending = queue.events();
    for (std::uint32_t p = 0; p < n; ++p) {
      const Disk& d = disks[p];
      const Vec2 x = position_at(d, now);
      if (x.x() < d.ix * cell_side - slack || x.x() > (d.ix + 1) * cell_side + slack ||
          x.y() < d.iy * cell_side - slack || x.y() > (d.iy + 1) * cell_side + slack) {
        throw std::logic_error("particle " + std::to_string(p) + " outside its cell");
      }
      if (d.cell != cell_index(d.ix, d.iy)) throw std::logic_error("cell index and cell coordinates disagree");
      const Entry& e = pending[p];
      if (e.time < now) throw std::logic_error("an event lies in the past");
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        for (std::int64_t dx = -1; dx <= 1; ++dx) {
          for_each_in_cell(cells[cell_index(d.ix + dx, d.iy + dy)], [&](const Path& b) {
            const std::uint32_t q = b.particle;
            if (q <= p) return;
            const Vec2 r = minimum_image(Vec2(position_at(disks[q], now) - x), box);
            if (r.squaredNorm() < 1.0 - 1e-9) {
              throw std::logic_error("particles " + std::to_string(p) + " and " + std::to_string(q) + " overlap");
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
    out.value<std::uint8_t>(options.log_merges ? 1 : 0);
    out.vector(disks);
    out.vector(best);
    out.vector(log);
    out.vector(id_of);
  }

  // The rest of a saved gas, after its box and particle count (which chose the cells).
  static std::unique_ptr<ElasticGas::CellGas> load(ArchiveReader& in, SimulationOptions options, double box,
                                                   std::uint64_t particles, std::int64_t cells) {
    ParticleState shape;
    shape.box_size = box;
    shape.position.assign(particles, Vec2::Zero());
    shape.velocity.assign(particles, Vec2::Zero());
    const double now = in.value<double>();
    const auto target = in.value<std::uint32_t>();
    const auto counters = in.value<SimulationCounters>();
    options.log_merges = in.value<std::uint8_t>() != 0;
    auto gas = std::make_unique<CellGasOf>(shape, std::move(options), cells);
    gas->now = now;
    gas->counters = counters;
    std::vector<Disk> disks;
    in.vector(disks);
    in.vector(gas->best);
    in.vector(gas->log);
    in.vector(gas->id_of);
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
      if (!std::isfinite(d.anchor_time) ||
          (d.last_partner != kNone && d.last_partner >= particles) || (b.partner != kNone && b.partner >= particles)) {
        throw ArchiveError("elastic gas: malformed particle record");
      }
    }
    // The order within a cell's list never matters: contacts are compared under a total order.
    gas->disks = std::move(disks);
    gas->relink_all();
    gas->rebuild_queue();
    gas->set_target(target);
    return gas;
  }

  SimulationOptions options;
  double box;
  double half_box;
  std::uint32_t n;
  std::int64_t m;  // cells per axis
  std::int64_t tiles;  // tiles of kTile x kTile cells per axis (the last ones partly outside the box)
  double cell_side;
  double now = 0.0;
  std::vector<Disk> disks;
  std::vector<Cell> cells;
  std::vector<BestContact> best;
  std::vector<std::uint32_t> id_of;     // the input id of the particle stored at each index
  ParticleEventCalendar queue;
  SimulationCounters counters;
  std::vector<MergeRecord> log;
  std::uint32_t target = 0;
  std::size_t below_target = 0;

  double time() const override { return now; }
  std::uint32_t particle_count() const override { return n; }
  void release_predictions() override {
    queue = ParticleEventCalendar{};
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
  if (is_dense(box, particles)) return CellGasOf<2>::load(in, std::move(options), box, particles, cells);
  return CellGasOf<5>::load(in, std::move(options), box, particles, cells);
}

}  // namespace

// --- the public face ---------------------------------------------------------------------

ElasticGas::ElasticGas(ParticleState initial, SimulationOptions options) {
  if (initial.size() >= UINT32_MAX) throw std::invalid_argument("ElasticGas: too many particles");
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
bool ElasticGas::uses_cell_list() const { return cells_ != nullptr; }

double ElasticGas::kinetic_energy() const {
  return cells_ ? cells_->kinetic_energy() : general_->kinetic_energy();
}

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
  require_whole("save");
  ArchiveWriter out;
  out.value(kFormat);
  if (cells_) {
    out.value(kCellListTag);
    cells_->save(out);
    return out.bytes();
  }
  out.value(kGeneralTag);
  out.string(general_->save());
  return out.bytes();
}

std::unique_ptr<ElasticGas> ElasticGas::load(std::string_view bytes, SimulationOptions options) {
  ArchiveReader in(bytes);
  const auto format = in.value<std::uint32_t>();
  if (format == 0x47415332) {
    throw ArchiveError("elastic-gas state of an earlier format (GAS2, other cells); this build reads GAS3");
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
