// The hard-disk gas of the elastic phase. Why it is exact: for every two particles in
// neighbouring cells, their contact time is no earlier than the best contact one of them
// holds (its own event comes no later than that). A collision re-predicts both particles
// over their whole 3x3 neighbourhood; a crossing predicts the crossing particle against the
// row or column of cells it newly neighbours and keeps its best contact if that is still
// valid (its partner has not collided since), otherwise it re-predicts over the whole
// neighbourhood; a best contact found stale when it comes due is re-predicted the same way.
// Disks in cells that are not neighbours are more than one cell side (> 1) apart.
#include "fractal/elastic_gas.hpp"

#include <tbb/blocked_range.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <tbb/partitioner.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <mutex>
#include <stdexcept>

#include "fractal/archive.hpp"
#include "fractal/contact_time.hpp"
#include "fractal/particle_event_calendar.hpp"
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

constexpr std::uint64_t kProgressEvery = 4096;
constexpr std::uint64_t kStallEventsBase = 1'000'000;
constexpr std::uint64_t kStallEventsPerParticle = 1000;
constexpr std::uint32_t kFormat = 0x47415332;  // "GAS2"
// Rows of cells within which an event of one strip may touch what an event of the next
// strip touches (see the header): such events run in the order of one event list.
constexpr std::int64_t kStripMargin = 8;
constexpr std::int64_t kMinStripRows = 2 * kStripMargin + 2;
// Turns a strip spins waiting for a neighbour before it hands its thread back.
constexpr int kSpinsBeforeReturning = 1 << 14;

inline void spin_pause() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#endif
}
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

// A particle's path as its cell holds it: what the predictions of its neighbours read.
struct Path {
  Vec2 anchor;
  Vec2 velocity;
  double anchor_time;
  std::uint32_t particle;
  std::uint32_t unused;
};
static_assert(sizeof(Path) == 48);

// A cell holds the paths of its first kSlots particles in one 256-byte block, so that a
// prediction reads a neighbour cell and its candidates in one DRAM access instead of a cell
// head and then each candidate (at N = 10^6 a dependent access costs about 300 ns). A cell
// holds 2.25 particles on average; further ones (a few % of cells in a dilute gas, none in a
// dense one: a cell of side 1.5 fits five disks at most) are listed through Disk::next and
// read from the disks. Slot copies are rewritten whenever a path changes (collide).
constexpr std::uint32_t kSlots = 5;
struct alignas(64) Cell {
  std::uint32_t count = 0;     // slots in use
  std::uint32_t overflow = kNone;  // first particle beyond the slots
  Path slot[kSlots];
};
static_assert(sizeof(Cell) == 256);

// The first contact a particle has found since its last collision (partner kNone: none).
struct BestContact {
  double time;
  std::uint32_t partner;
  std::uint32_t partner_collisions;  // the partner's collision count when it was found
};

std::int64_t cells_per_axis_for(double box, std::size_t particles) {
  if (particles < 2 || !(box > 0.0)) return 0;
  const double spacing = box / std::sqrt(static_cast<double>(particles));
  const double side = std::max(kMinCellSide, kCellSpacings * spacing);
  // Few particles in a big box: still five cells, when they are wide enough.
  const double cells = std::max(std::floor(box / side), std::min(5.0, std::floor(box / kMinCellSide)));
  return cells >= static_cast<double>(kMinCellsPerAxis) ? static_cast<std::int64_t>(cells) : 0;
}

}  // namespace

namespace {

// What a prediction needs besides the gas: the time and the counters to add to.
struct Context {
  double now = 0.0;
  SimulationCounters counters;  // since the last fold into the gas's totals
};

struct Message {
  Entry event;  // the particle's (event.owner's) new event, or the particle to drop
  bool drop;
};

// An event published by one writer at a time and read by others without a lock (a
// sequence lock): a strip's progress, read by its neighbours at every event near them.
class PublishedEvent {
 public:
  void store(const Entry& e) {
    const std::uint32_t s = sequence_.load(std::memory_order_relaxed);
    sequence_.store(s + 1, std::memory_order_relaxed);
    std::atomic_thread_fence(std::memory_order_release);
    time_.store(e.time, std::memory_order_relaxed);
    owner_.store(e.owner, std::memory_order_relaxed);
    partner_.store(e.partner, std::memory_order_relaxed);
    sequence_.store(s + 2, std::memory_order_release);
  }
  Entry load() const {
    for (;;) {
      const std::uint32_t s = sequence_.load(std::memory_order_acquire);
      if ((s & 1) == 0) {
        const Entry e{time_.load(std::memory_order_relaxed), owner_.load(std::memory_order_relaxed),
                      partner_.load(std::memory_order_relaxed)};
        std::atomic_thread_fence(std::memory_order_acquire);
        if (sequence_.load(std::memory_order_relaxed) == s) return e;
      }
      spin_pause();
    }
  }

 private:
  std::atomic<std::uint32_t> sequence_{0};
  std::atomic<double> time_{kNever};
  std::atomic<std::uint32_t> owner_{kNone}, partner_{kNone};
};

// One strip of rows of cells and what it needs to run its events on its own thread: its
// particles' events, its clock and counters, and what its neighbours read.
struct Strip : Context {
  std::uint32_t index = 0, below = 0, above = 0;  // neighbours across the lower / upper edge
  std::int64_t lo = 0, hi = 0;                    // rows [lo, hi)
  ParticleEventCalendar queue;
  std::vector<MergeRecord> log;
  std::size_t reached = 0;  // particles that reached the collision target since the last fold
  // Read by the neighbours: `progress` is no later (under the total order) than any event
  // this strip has still to run, apart from its mail; `mail_first` is the earliest event in
  // the inbox (written under `mutex`, with the inbox). A neighbour runs an event near the
  // shared edge only while it comes before both.
  alignas(64) PublishedEvent progress;
  alignas(64) PublishedEvent mail_first;
  std::atomic<bool> has_mail{false};
  std::mutex mutex;
  Entry mail_first_value{kNever, kNone, kNone};
  std::vector<Message> inbox, taken;
};

}  // namespace

struct ElasticGas::CellGas {
  CellGas(const ParticleState& initial, SimulationOptions opts, std::int64_t cells_per_axis)
      : options(std::move(opts)),
        box(initial.box_size),
        half_box(0.5 * initial.box_size),
        n(static_cast<std::uint32_t>(initial.size())),
        m(cells_per_axis),
        cell_side(box / static_cast<double>(cells_per_axis)),
        disks(n),
        cells(static_cast<std::size_t>(m * m)),
        best(n, BestContact{kNever, kNone, 0}),
        id_of(n) {
    // Particles are stored cell by cell (row-major over cells, input order within a cell),
    // so that neighbours start out near each other in memory (a counting sort by cell), and
    // a strip's particles lie together.
    {
      std::vector<std::uint32_t> cell_of(n), start(cells.size() + 1, 0);
      for (std::uint32_t p = 0; p < n; ++p) {
        const Vec2 x = wrap(initial.position[p], box);
        cell_of[p] = cell_index(cell_coordinate(x.x()), cell_coordinate(x.y()));
        ++start[cell_of[p] + 1];
      }
      for (std::size_t c = 0; c < cells.size(); ++c) start[c + 1] += start[c];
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
  std::uint32_t cell_index(std::int64_t cx, std::int64_t cy) const {
    return wrapped(cy) * static_cast<std::uint32_t>(m) + wrapped(cx);
  }
  // A strip reads the row of its next event's particle before it knows whether a neighbour
  // is running an event that moves that particle (then it waits): the cell is atomic.
  std::uint32_t cell_of(std::uint32_t p) const {
    return std::atomic_ref<std::uint32_t>(const_cast<std::uint32_t&>(disks[p].cell)).load(std::memory_order_relaxed);
  }
  void set_cell(std::uint32_t p, std::uint32_t c) {
    std::atomic_ref<std::uint32_t>(disks[p].cell).store(c, std::memory_order_relaxed);
  }
  std::int64_t row_of(std::uint32_t p) const { return cell_of(p) / static_cast<std::uint32_t>(m); }
  // Cell coordinates from the (wrapped) anchor.
  void place_in_cell(std::uint32_t p) {
    Disk& d = disks[p];
    d.ix = cell_coordinate(d.anchor.x());
    d.iy = cell_coordinate(d.anchor.y());
    set_cell(p, cell_index(d.ix, d.iy));
  }
  Path path_of(std::uint32_t p) const {
    const Disk& d = disks[p];
    return {d.anchor, d.velocity, d.anchor_time, p, 0};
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

  // A particle's collision count is the one field that an event reads from a particle that
  // may have moved far away since (its best contact's partner, to see whether it has
  // collided): atomic, so that such a read while that particle's strip runs it is defined.
  // Its value there only needs to tell "changed" from "unchanged" (see the header).
  std::uint32_t collisions_of(std::uint32_t p) const {
    return std::atomic_ref<std::uint32_t>(const_cast<std::uint32_t&>(disks[p].collisions)).load(std::memory_order_relaxed);
  }
  void count_collision(std::uint32_t p, Strip& s) {
    const std::uint32_t c = collisions_of(p) + 1;
    std::atomic_ref<std::uint32_t>(disks[p].collisions).store(c, std::memory_order_relaxed);
    if (c == target) ++s.reached;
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
    while (d > half_box) d -= box;
    while (d < -half_box) d += box;
    return d;
  }

  // Contact time of i (at position x now) and the particle of path b from now, in the
  // nearest image (their neighbouring-cell image). Two particles that have just collided with
  // each other and still touch are receding, whatever the round-off in their relative
  // velocity says.
  double contact(double now, std::uint32_t i, const Vec2& x, const Path& b) const {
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
    return c.partner == kNone || collisions_of(c.partner) == c.partner_collisions;
  }

  // --- prediction ----------------------------------------------------------------------

  // Offers every particle of the given cells to i's best contact. The cells' blocks (the
  // lines that hold the count and the first three slots) are fetched together before any is
  // read: at N = 10^6 each is a DRAM access.
  template <std::size_t kCells>
  void offer_cells(Context& s, std::uint32_t i, const Vec2& x, const std::uint32_t (&near)[kCells], Entry& found) {
    for (std::size_t k = 0; k < kCells; ++k) {
      const char* block = reinterpret_cast<const char*>(&cells[near[k]]);
      __builtin_prefetch(block);
      __builtin_prefetch(block + 64);
      __builtin_prefetch(block + 128);
    }
    for (std::size_t k = 0; k < kCells; ++k) {
      for_each_in_cell(cells[near[k]], [&](const Path& b) {
        if (b.particle == i) return;
        ++s.counters.candidate_pairs;
        const double t = contact(s.now, i, x, b);
        if (t == kNever) return;
        const Entry e{t, i, b.particle};
        if (e.before(found)) found = e;
      });
    }
  }

  void keep(std::uint32_t i, const Entry& found) {
    best[i] = found.partner == kNone ? BestContact{kNever, kNone, 0}
                                     : BestContact{found.time, found.partner, collisions_of(found.partner)};
  }

  // i against its whole 3x3 neighbourhood.
  void predict_neighbourhood(Context& s, std::uint32_t i) {
    ++s.counters.predictions;
    const Disk& d = disks[i];
    const Vec2 x = position_at(d, s.now);
    Entry found{kNever, i, kNone};
    std::uint32_t near[9];
    for (std::int64_t dy = -1, k = 0; dy <= 1; ++dy) {
      for (std::int64_t dx = -1; dx <= 1; ++dx) near[k++] = cell_index(d.ix + dx, d.iy + dy);
    }
    offer_cells(s, i, x, near, found);
    keep(i, found);
  }

  // After i stepped one cell along x (axis 0) or y (axis 1) in direction step: the three
  // cells it newly neighbours, on top of a still valid best contact.
  void predict_entered(Context& s, std::uint32_t i, int axis, int step) {
    if (!valid(best[i])) {
      predict_neighbourhood(s, i);
      return;
    }
    ++s.counters.predictions;
    const Disk& d = disks[i];
    const Vec2 x = position_at(d, s.now);
    Entry found{best[i].time, i, best[i].partner};
    std::uint32_t near[3];
    for (std::int64_t k = -1; k <= 1; ++k) {
      near[k + 1] = axis == 0 ? cell_index(d.ix + step, d.iy + k) : cell_index(d.ix + k, d.iy + step);
    }
    offer_cells(s, i, x, near, found);
    keep(i, found);
  }

  // i's event at time `now`: its best contact or its next crossing, whichever comes first.
  Entry event_of(std::uint32_t i, double now) const {
    const Disk& d = disks[i];
    const Entry crossing{std::max(now, std::min(crossing_x(d), crossing_y(d))), i, kNone};
    const Entry contact_event{best[i].time, i, best[i].partner};
    return best[i].partner != kNone && contact_event.before(crossing) ? contact_event : crossing;
  }

  // Every particle against its neighbourhood (reads the cells, writes only its own best
  // contact: in parallel, the counters summed), then the strips and the window.
  // Whether the gas can run in two strips or more: then its windows (and its first
  // prediction) are the work that the task pool shares, whatever the number of threads.
  bool splittable() const { return m / kMinStripRows >= 2; }

  void predict_all() {
    const auto started = std::chrono::steady_clock::now();
    std::atomic<std::uint64_t> predictions{0}, candidates{0};
    tbb::parallel_for(tbb::blocked_range<std::uint32_t>(0, n, 4096), [&](const tbb::blocked_range<std::uint32_t>& r) {
      Context local;
      local.now = now;
      for (std::uint32_t p = r.begin(); p != r.end(); ++p) predict_neighbourhood(local, p);
      predictions += local.counters.predictions;
      candidates += local.counters.candidate_pairs;
    });
    counters.predictions += predictions;
    counters.candidate_pairs += candidates;
    make_strips();
    if (splittable()) parallel_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    // The first window: about one event per particle (the mean delay to a particle's event).
    double sum = 0.0;
    std::size_t finite = 0;
    for (std::uint32_t p = 0; p < n; ++p) {
      const double t = event_of(p, now).time;
      if (std::isfinite(t)) {
        sum += t - now;
        ++finite;
      }
    }
    window_length = finite > 0 && sum > 0.0 ? sum / static_cast<double>(finite) : kNever;
    window_first_event = counters.events;
    window_end = now + window_length;
  }

  // --- strips --------------------------------------------------------------------------

  // Strips of whole rows of cells; a strip keeps the events of the particles in its rows.
  // An event reads and writes cells and particles at most kStripMargin rows from its own
  // particle's row (see the header), so events of two strips that are further from each
  // other's rows never touch the same data: each strip runs those alone. An event within
  // kStripMargin rows of a neighbour strip runs only once it comes before everything that
  // neighbour has still to run (its progress and its mail), and the neighbour waits for it
  // likewise: every pair of events that touch the same data runs in the order of a single
  // event list, so the run is that of one strip, bit for bit, for any number of strips.
  void make_strips() {
    std::size_t count = options.gas_strips != 0
                            ? options.gas_strips
                            : tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
    count = std::min<std::size_t>(count, static_cast<std::size_t>(m / kMinStripRows));
    // A run that stops after a number of events must stop at that event: one strip.
    if (options.max_events != UINT64_MAX) count = 1;
    count = std::max<std::size_t>(count, 1);
    strips.clear();
    row_strip.assign(static_cast<std::size_t>(m), 0);
    for (std::size_t k = 0; k < count; ++k) {
      auto s = std::make_unique<Strip>();
      s->index = static_cast<std::uint32_t>(k);
      s->below = static_cast<std::uint32_t>((k + count - 1) % count);
      s->above = static_cast<std::uint32_t>((k + 1) % count);
      s->lo = static_cast<std::int64_t>(k) * m / static_cast<std::int64_t>(count);
      s->hi = static_cast<std::int64_t>(k + 1) * m / static_cast<std::int64_t>(count);
      for (std::int64_t r = s->lo; r < s->hi; ++r) row_strip[static_cast<std::size_t>(r)] = s->index;
      strips.push_back(std::move(s));
    }
    rebuild_queues();
  }

  // Every particle's event from its best contact and its cell, in its strip's calendar: the
  // calendars after the predictions or a load.
  void rebuild_queues() {
    std::vector<std::vector<std::uint32_t>> owned(strips.size());
    for (std::uint32_t p = 0; p < n; ++p) owned[row_strip[static_cast<std::size_t>(row_of(p))]].push_back(p);
    tbb::parallel_for(std::size_t{0}, strips.size(), [&](std::size_t k) {
      Strip& s = *strips[k];
      s.now = now;
      if (strips.size() == 1) {
        s.queue.assign(n, [this](std::uint32_t p) { return event_of(p, now); });
      } else {
        s.queue.assign_some(n, owned[k], [this](std::uint32_t p) { return event_of(p, now); });
      }
      s.progress.store(s.queue.top());
      s.mail_first_value = Entry{kNever, kNone, kNone};
      s.mail_first.store(s.mail_first_value);
      s.inbox.clear();
      s.has_mail = false;
    });
  }

  // Relinks the cells from the particles' cells: in each cell, particles in index order.
  void relink_all() {
    std::fill(cells.begin(), cells.end(), Cell{});
    for (std::uint32_t p = 0; p < n; ++p) link(p);
  }

  static void send(Strip& to, const Message& message) {
    const std::lock_guard<std::mutex> lock(to.mutex);
    to.inbox.push_back(message);
    if (!message.drop && message.event.before(to.mail_first_value)) {
      to.mail_first_value = message.event;
      to.mail_first.store(message.event);
    }
    to.has_mail.store(true, std::memory_order_release);
  }

  // Takes in the inbox and publishes the strip's progress (before the mail is shown gone:
  // a neighbour reads the mail first, then the progress).
  static void absorb(Strip& s) {
    const std::lock_guard<std::mutex> lock(s.mutex);
    s.taken.swap(s.inbox);
    s.has_mail.store(false, std::memory_order_relaxed);
    for (const Message& message : s.taken) {
      if (message.drop) {
        s.queue.remove(message.event.owner);
      } else {
        s.queue.update(message.event);
      }
    }
    s.taken.clear();
    s.progress.store(s.queue.top());
    s.mail_first_value = Entry{kNever, kNone, kNone};
    s.mail_first.store(s.mail_first_value);
  }

  static void publish(Strip& s) { s.progress.store(s.queue.top()); }

  // Whether e comes before everything strip x has still to run.
  static bool comes_before(const Entry& e, const Strip& x) {
    if (!e.before(x.mail_first.load())) return false;
    return e.before(x.progress.load());
  }

  // Whether s may run e now: always when e's particle is far from the other strips' rows,
  // else once e comes before what the near neighbours have still to run and no mail has
  // come in meanwhile (mail is sent before the sender's progress moves on).
  bool clear_to_run(Strip& s, const Entry& e) {
    if (strips.size() == 1) return true;
    const std::int64_t row = row_of(e.owner);
    const bool near_below = row - s.lo < kStripMargin, near_above = s.hi - 1 - row < kStripMargin;
    if (!near_below && !near_above) return true;
    if (near_below && !comes_before(e, *strips[s.below])) return false;
    if (near_above && (!near_below || s.above != s.below) && !comes_before(e, *strips[s.above])) return false;
    return !s.has_mail.load(std::memory_order_acquire);
  }

  // After an event of strip s changed q's event (q was in strip `was` before it): q's new
  // event goes to the strip of q's row now, and the old one is dropped where it was.
  void deliver(Strip& s, std::uint32_t q, std::uint32_t was) {
    const Entry e = event_of(q, s.now);
    const std::uint32_t is = row_strip[static_cast<std::size_t>(row_of(q))];
    if (is == s.index) {
      if (was != s.index) send(*strips[was], {e, true});
      s.queue.update(e);
      return;
    }
    if (was == s.index) {
      s.queue.remove(q);
    } else if (was != is) {
      send(*strips[was], {e, true});
    }
    send(*strips[is], {e, false});
  }

  // --- events --------------------------------------------------------------------------

  void cross(Strip& s, std::uint32_t i) {
    ++s.counters.refreshes;
    if (best[i].partner != kNone) __builtin_prefetch(&disks[best[i].partner]);  // valid() reads it
    Disk& d = disks[i];
    const bool along_x = crossing_x(d) <= crossing_y(d);
    const int step = (along_x ? d.velocity.x() : d.velocity.y()) > 0.0 ? 1 : -1;
    unlink(i);
    if (along_x) {
      d.ix += step;
    } else {
      d.iy += step;
    }
    set_cell(i, cell_index(d.ix, d.iy));
    link(i);
    predict_entered(s, i, along_x ? 0 : 1, step);
    deliver(s, i, s.index);
  }

  // Moves a particle's anchor to now (wrapped); its cell is recomputed from the new anchor.
  void anchor(const Context& s, std::uint32_t p) {
    Disk& d = disks[p];
    d.anchor = wrap(position_at(d, s.now), box);
    d.anchor_time = s.now;
    const std::uint32_t old_cell = cell_of(p);
    place_in_cell(p);
    if (cell_of(p) != old_cell) {
      const std::uint32_t new_cell = cell_of(p);
      set_cell(p, old_cell);
      unlink(p);
      set_cell(p, new_cell);
      link(p);
    }
  }

  void collide(Strip& s, std::uint32_t i, std::uint32_t j) {
    const std::uint32_t j_was = row_strip[static_cast<std::size_t>(row_of(j))];
    anchor(s, i);
    anchor(s, j);
    Disk& a = disks[i];
    Disk& b = disks[j];
    const Vec2 d = minimum_image(Vec2(b.anchor - a.anchor), box);
    const Vec2 normal = d / d.norm();
    const Vec2 delta = (a.velocity - b.velocity).dot(normal) * normal;
    a.velocity -= delta;
    b.velocity += delta;
    ++s.counters.elastic_collisions;
    count_collision(i, s);
    count_collision(j, s);
    a.last_partner = j;
    b.last_partner = i;
    copy_path(i);
    copy_path(j);
    if (options.log_merges) s.log.push_back({s.now, std::min(id_of[i], id_of[j]), std::max(id_of[i], id_of[j]), 2});
    predict_neighbourhood(s, i);
    predict_neighbourhood(s, j);
    deliver(s, i, s.index);
    deliver(s, j, j_was);
  }

  // Runs e, the top of s's calendar.
  void run_event(Strip& s, const Entry& e) {
    // What this event reads first, fetched together (each a DRAM access at N = 10^6), and
    // what the next event most likely reads, fetched while this one is processed.
    __builtin_prefetch(&best[e.owner]);
    if (e.partner != kNone) __builtin_prefetch(&disks[e.partner]);
    if (const Entry* next = s.queue.runner_up()) {
      __builtin_prefetch(&disks[next->owner]);
      __builtin_prefetch(&best[next->owner]);
    }
    ++s.counters.events;
    s.now = e.time;
    if (e.partner == kNone) {
      cross(s, e.owner);
      return;
    }
    if (collisions_of(e.partner) != best[e.owner].partner_collisions) {
      ++s.counters.stale_events;
      predict_neighbourhood(s, e.owner);
      deliver(s, e.owner, s.index);
      return;
    }
    collide(s, e.owner, e.partner);
  }

  // Adds the strips' counters, collisions and logs to the gas's.
  void fold() {
    for (auto& sp : strips) {
      Strip& s = *sp;
      const SimulationCounters& c = s.counters;
      counters.events += c.events;
      counters.stale_events += c.stale_events;
      counters.elastic_collisions += c.elastic_collisions;
      counters.refreshes += c.refreshes;
      counters.predictions += c.predictions;
      counters.candidate_pairs += c.candidate_pairs;
      s.counters = SimulationCounters{};
      below_target -= std::min(below_target, s.reached);
      s.reached = 0;
      log.insert(log.end(), s.log.begin(), s.log.end());
      s.log.clear();
    }
  }

  // One strip alone: every event before the window's end, with the per-event checks. Stops
  // early (returns false, the totals folded, the gas's time that of its last event) at a
  // limit.
  bool run_alone(Strip& s, StopReason& stop) {
    while (s.queue.top().time < window_end) {
      const std::uint64_t events = counters.events + s.counters.events;
      if (options.validate_every != 0 && events - validated_at >= options.validate_every) {
        now = now_of(s);
        fold();
        validate_now();
        validated_at = counters.events;
      }
      if (events % kProgressEvery == 0 && (options.between_events || options.progress)) {
        now = now_of(s);
        fold();
        if (options.progress) options.progress({"thermalize", now, n, counters.events, counters.elastic_collisions});
        if (options.between_events) options.between_events();
      }
      const bool interrupted = options.interrupt != nullptr && options.interrupt->load(std::memory_order_relaxed);
      if (events >= options.max_events || interrupted) {
        stop = interrupted && events < options.max_events ? StopReason::interrupted : StopReason::max_events;
        now = now_of(s);
        fold();
        return false;
      }
      run_event(s, s.queue.top());
    }
    fold();
    return true;
  }
  double now_of(const Strip& s) const { return std::max(now, s.now); }

  // Every strip runs its events before the window's end on the task pool. A strip that has
  // to wait for a neighbour spins a while (when there is a thread for every strip), then
  // returns, since the pool need not run every strip at once; the rounds repeat until no
  // strip has an event left before the end.
  void run_together() {
    const bool patient = strips.size() <= static_cast<std::size_t>(tbb::this_task_arena::max_concurrency());
    for (;;) {
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, strips.size(), 1), [&](const tbb::blocked_range<std::size_t>& r) {
        for (std::size_t k = r.begin(); k != r.end(); ++k) run_strip(*strips[k], patient);
      }, tbb::simple_partitioner());
      bool done = true;
      for (auto& s : strips) {
        absorb(*s);
        if (s->queue.top().time < window_end) done = false;
      }
      if (done) return;
    }
  }

  void run_strip(Strip& s, bool patient) {
    int waited = 0;
    for (;;) {
      if (s.has_mail.load(std::memory_order_acquire)) absorb(s);
      const Entry e = s.queue.top();
      if (!(e.time < window_end)) return;
      if (!clear_to_run(s, e)) {
        if (!patient || ++waited > kSpinsBeforeReturning) return;
        for (int k = 0; k < 16; ++k) spin_pause();  // leave the neighbour's lines alone a while
        continue;
      }
      waited = 0;
      run_event(s, e);
      publish(s);
    }
  }

  StopReason run() {
    validated_at = counters.events;
    for (;;) {
      if (below_target == 0) break;
      if (strips.size() > 1) {
        if (options.validate_every != 0 && counters.events - validated_at >= options.validate_every) {
          validate_now();
          validated_at = counters.events;
        }
        if (counters.events >= options.max_events) return StopReason::max_events;
        if (options.interrupt != nullptr && options.interrupt->load(std::memory_order_relaxed)) {
          return StopReason::interrupted;
        }
      }
      bool no_events = true;
      for (const auto& s : strips) no_events = no_events && s->queue.top().time == kNever;
      if (no_events) return StopReason::no_more_events;
      const std::uint64_t collisions_before = counters.elastic_collisions;
      const auto started = std::chrono::steady_clock::now();
      const auto count_time = [&] {
        if (splittable()) parallel_wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
      };
      if (strips.size() == 1) {
        StopReason stop = StopReason::done;
        const bool whole = run_alone(*strips.front(), stop);
        count_time();
        if (!whole) return stop;
      } else {
        run_together();
        count_time();
        fold();
        if (options.progress) options.progress({"thermalize", window_end, n, counters.events, counters.elastic_collisions});
        if (options.between_events) {
          now = window_end;
          options.between_events();
        }
      }
      end_window();
      if (counters.elastic_collisions == collisions_before) {
        since_contact += counters.events - window_first_event_before;
        if (all_velocities_equal()) return StopReason::no_more_events;
        if (since_contact > kStallEventsBase + kStallEventsPerParticle * n) return StopReason::stalled;
      } else {
        since_contact = 0;
      }
    }
    if (options.validate_every != 0) validate_now();
    return StopReason::done;
  }

  // The gas stands at the window's end: every event before it has run, none after. The next
  // window is sized for about one event per particle from this one's count (a count that
  // no strip layout changes), within a factor of two.
  void end_window() {
    now = window_end;
    // The window's collisions in their total order (time, lower id, higher id), whichever
    // strip ran them.
    std::sort(log.begin() + static_cast<std::ptrdiff_t>(window_first_log), log.end(), [](const MergeRecord& x, const MergeRecord& y) {
      if (x.time != y.time) return x.time < y.time;
      return x.particle_i != y.particle_i ? x.particle_i < y.particle_i : x.particle_j < y.particle_j;
    });
    window_first_log = log.size();
    const std::uint64_t events = counters.events - window_first_event;
    const double factor = events == 0 ? 2.0 : std::clamp(static_cast<double>(n) / static_cast<double>(events), 0.5, 2.0);
    window_length *= factor;
    window_first_event_before = window_first_event;
    window_first_event = counters.events;
    window_end = std::max(window_end + window_length, std::nextafter(window_end, kNever));
  }

  bool all_velocities_equal() const {
    for (const Disk& d : disks) {
      if (d.velocity != disks.front().velocity) return false;
    }
    return true;
  }

  void set_target(std::uint32_t collisions) {
    target = collisions;
    below_target = 0;
    for (std::uint32_t p = 0; p < n; ++p) below_target += collisions_of(p) < collisions ? 1 : 0;
  }

  StopReason thermalize(std::uint32_t collisions) {
    set_target(collisions);
    return run();
  }

  // --- checks --------------------------------------------------------------------------

  // Each particle's pending event, from its strip's calendar (checks that it is there and
  // only there).
  std::vector<Entry> pending_events() const {
    std::vector<Entry> pending(n, Entry{kNever, kNone, kNone});
    for (const auto& s : strips) {
      s->queue.validate();
      const std::vector<Entry> events = s->queue.events();
      for (std::uint32_t p = 0; p < n; ++p) {
        if (events[p].owner != p) continue;
        if (pending[p].owner != kNone) throw std::logic_error("particle " + std::to_string(p) + " has events in two strips");
        if (row_strip[static_cast<std::size_t>(row_of(p))] != s->index) {
          throw std::logic_error("particle " + std::to_string(p) + " has its event in another strip than its row's");
        }
        pending[p] = events[p];
      }
    }
    for (std::uint32_t p = 0; p < n; ++p) {
      if (pending[p].owner != p) throw std::logic_error("particle " + std::to_string(p) + " has no event");
    }
    return pending;
  }

  void validate() const {
    std::size_t listed = 0;
    for (std::uint32_t c = 0; c < cells.size(); ++c) {
      if (cells[c].count > kSlots || (cells[c].overflow != kNone && cells[c].count < kSlots)) {
        throw std::logic_error("cell slots broken");
      }
      for_each_in_cell(cells[c], [&](const Path& b) {
        if (b.particle >= n) throw std::logic_error("an unknown particle in a cell");
        const Path own = path_of(b.particle);
        if (disks[b.particle].cell != c) throw std::logic_error("particle listed in the wrong cell");
        if (b.anchor != own.anchor || b.velocity != own.velocity || b.anchor_time != own.anchor_time) {
          throw std::logic_error("a cell's copy of a path is out of date");
        }
        if (++listed > n) throw std::logic_error("cells list a particle twice");
      });
    }
    if (listed != n) throw std::logic_error("a particle is missing from the cells");
    const double slack = 1e-9 * std::max(1.0, box);
    const std::vector<Entry> pending = pending_events();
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

  ParticleState state() const {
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

  void save(ArchiveWriter& out) const {
    out.value(box);
    out.value<std::uint64_t>(n);
    out.value(now);
    out.value(target);
    out.value(counters);
    out.value<std::uint8_t>(options.log_merges ? 1 : 0);
    out.value(window_end);
    out.value(window_length);
    out.value(window_first_event);
    out.value(window_first_event_before);
    out.value(since_contact);
    out.value<std::uint64_t>(window_first_log);
    out.vector(disks);
    out.vector(best);
    out.vector(log);
    out.vector(id_of);
  }

  static std::unique_ptr<CellGas> load(ArchiveReader& in, SimulationOptions options) {
    ParticleState shape;
    shape.box_size = in.value<double>();
    const auto particles = in.value<std::uint64_t>();
    const std::int64_t cells = cells_per_axis_for(shape.box_size, particles);
    if (cells == 0 || particles > UINT32_MAX - 1) throw ArchiveError("elastic gas: box and particle count do not fit a cell list");
    shape.position.assign(particles, Vec2::Zero());
    shape.velocity.assign(particles, Vec2::Zero());
    const double now = in.value<double>();
    const auto target = in.value<std::uint32_t>();
    const auto counters = in.value<SimulationCounters>();
    options.log_merges = in.value<std::uint8_t>() != 0;
    auto gas = std::make_unique<CellGas>(shape, std::move(options), cells);
    gas->now = now;
    gas->counters = counters;
    gas->window_end = in.value<double>();
    gas->window_length = in.value<double>();
    gas->window_first_event = in.value<std::uint64_t>();
    gas->window_first_event_before = in.value<std::uint64_t>();
    gas->since_contact = in.value<std::uint64_t>();
    const auto first_log = in.value<std::uint64_t>();
    if (!(gas->window_end >= now) || !(gas->window_length > 0.0) || gas->window_first_event > counters.events) {
      throw ArchiveError("elastic gas: malformed window");
    }
    std::vector<Disk> disks;
    in.vector(disks);
    in.vector(gas->best);
    in.vector(gas->log);
    in.vector(gas->id_of);
    if (disks.size() != particles || gas->best.size() != particles || gas->id_of.size() != particles) {
      throw ArchiveError("elastic gas: wrong particle count");
    }
    if (first_log > gas->log.size()) throw ArchiveError("elastic gas: malformed window");
    gas->window_first_log = static_cast<std::size_t>(first_log);
    std::vector<bool> seen(particles, false);
    for (const std::uint32_t id : gas->id_of) {
      if (id >= particles || seen[id]) throw ArchiveError("elastic gas: malformed particle order");
      seen[id] = true;
    }
    for (std::uint32_t p = 0; p < particles; ++p) {
      const Disk& d = disks[p];
      const BestContact& b = gas->best[p];
      if (d.cell != gas->cell_index(d.ix, d.iy) || !std::isfinite(d.anchor_time) ||
          (d.last_partner != kNone && d.last_partner >= particles) || (b.partner != kNone && b.partner >= particles)) {
        throw ArchiveError("elastic gas: malformed particle record");
      }
    }
    // The order within a cell's list never matters: contacts are compared under a total order.
    gas->disks = std::move(disks);
    gas->relink_all();
    gas->make_strips();
    gas->set_target(target);
    return gas;
  }

  SimulationOptions options;
  double box;
  double half_box;
  std::uint32_t n;
  std::int64_t m;  // cells per axis
  double cell_side;
  double now = 0.0;  // the gas's time when no event is running: a window's end, or a limit's stop
  std::vector<Disk> disks;
  std::vector<Cell> cells;
  std::vector<BestContact> best;
  std::vector<std::uint32_t> id_of;     // the input id of the particle stored at each index
  std::vector<std::unique_ptr<Strip>> strips;
  std::vector<std::uint32_t> row_strip;  // the strip of each row of cells
  // Windows: every strip runs its events before window_end, then the gas checks its target
  // and limits and sets the next end. The run stops only at a window's end (or, with one
  // strip, at a limit), so where it stops does not depend on the number of strips.
  double window_end = kNever;
  double window_length = kNever;
  std::uint64_t window_first_event = 0;         // counters.events when this window began
  std::uint64_t window_first_event_before = 0;  // ... and when the one before began
  std::uint64_t since_contact = 0;              // events since the last window with a collision
  std::size_t window_first_log = 0;             // log.size() when this window began
  std::uint64_t validated_at = 0;
  double parallel_wall = 0.0;  // seconds of work the task pool shares (splittable())
  SimulationCounters counters;
  std::vector<MergeRecord> log;
  std::uint32_t target = 0;
  std::size_t below_target = 0;
};

// --- the public face ---------------------------------------------------------------------

ElasticGas::ElasticGas(ParticleState initial, SimulationOptions options) {
  if (initial.size() >= UINT32_MAX) throw std::invalid_argument("ElasticGas: too many particles");
  const std::int64_t cells = cells_per_axis_for(initial.box_size, initial.size());
  if (cells == 0) {
    general_ = std::make_unique<Simulation>(initial, CollisionRule::elastic, std::move(options));
    return;
  }
  cells_ = std::make_unique<CellGas>(initial, std::move(options), cells);
  initial = ParticleState{};  // the disks hold it now
  cells_->predict_all();
}

ElasticGas::~ElasticGas() = default;

StopReason ElasticGas::thermalize(std::uint32_t collisions) {
  return cells_ ? cells_->thermalize(collisions) : general_->thermalize(collisions);
}

double ElasticGas::time() const { return cells_ ? cells_->now : general_->time(); }
std::size_t ElasticGas::particle_count() const { return cells_ ? cells_->n : general_->particle_count(); }
ParticleState ElasticGas::state() const { return cells_ ? cells_->state() : general_->state(); }
const SimulationCounters& ElasticGas::counters() const { return cells_ ? cells_->counters : general_->counters(); }
double ElasticGas::parallel_seconds() const { return cells_ ? cells_->parallel_wall : general_->parallel_seconds(); }
bool ElasticGas::uses_cell_list() const { return cells_ != nullptr; }

double ElasticGas::kinetic_energy() const {
  if (!cells_) return general_->kinetic_energy();
  double sum = 0.0;
  for (const auto& d : cells_->disks) sum += 0.5 * d.velocity.squaredNorm();
  return sum;
}

const std::vector<MergeRecord>& ElasticGas::collisions() const {
  static const std::vector<MergeRecord> none;
  return cells_ ? cells_->log : none;
}

void ElasticGas::validate() const {
  if (cells_) {
    cells_->validate();
  } else {
    general_->validate();
  }
}

std::string ElasticGas::save() const {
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
  if (in.value<std::uint32_t>() != kFormat) throw ArchiveError("not an elastic-gas state (wrong format tag)");
  const auto tag = in.value<std::uint8_t>();
  std::unique_ptr<ElasticGas> gas(new ElasticGas());
  if (tag == kCellListTag) {
    gas->cells_ = CellGas::load(in, std::move(options));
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
