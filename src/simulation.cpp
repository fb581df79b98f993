// The event loop and the rules it applies. Clusters are stored by id (the id of the
// particle that founded them); a merge keeps the larger cluster's frame and moves the
// smaller one's particles into it (union by size: O(N log N) moves in a run). Positions are
// lazy: a cluster is brought up to date (re-anchored) only when an event involves it.
#include "fractal/simulation.hpp"

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/global_control.h>
#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <unordered_map>
#include <utility>

#include "fractal/archive.hpp"
#include "fractal/broad_phase.hpp"
#include "fractal/cluster_tree.hpp"
#include "fractal/event_queue.hpp"
#include "fractal/narrow_phase.hpp"
#include "fractal/overlap.hpp"
#include "fractal/release_pages.hpp"

namespace fractal {

namespace {
constexpr std::uint32_t kNull = UINT32_MAX;
constexpr std::uint32_t kVersionMask = 0xFFFFFF;     // Event::version_b has 24 bits
constexpr std::uint32_t kVersionMaskA = 0x3FFFFFFF;  // Event::version_a has 30 bits
// Grid cells and prediction windows: the cell side in units of the mean cluster spacing
// L / sqrt(M), and the cells a window lets a cluster move (a window also lasts at most
// kWindowPerContactDelay times the delay to its earliest predicted contact).
struct Sizing {
  double cells_per_spacing;
  double window_cells;
};
constexpr Sizing kSizing{1.0, 1.0};
// In a dilute scene (particles covering less than kDiluteFraction of the box) clusters fly
// many cells between contacts and refreshes are most of the events (6.6 a merge at
// nu = 0.0078): larger cells and longer windows make fewer of them. The N = 10^6
// aggregations from their thermalized states (bench/RESULTS.md, twenty-second session): at
// nu = 0.0078 about 10 % faster and 15 MB smaller; at 0.078 no faster; at 0.78 10 % slower.
constexpr Sizing kDiluteSizing{1.3, 1.5};
constexpr double kDiluteFraction = 0.025;
constexpr double kMinCellSize = 1.0;
constexpr double kWindowPerContactDelay = 4.0;

Sizing sizing_for(std::size_t particles, double box) {
  return packing_fraction(particles, box) < kDiluteFraction ? kDiluteSizing : kSizing;
}
// Events between two collisions after which a run is declared stalled: generous, since
// each refresh moves a cluster by a cell or two.
constexpr std::uint64_t kStallEventsBase = 1'000'000;
constexpr std::uint64_t kStallEventsPerCluster = 1000;
// The elastic rule also stalls when time stops: disks in contact everywhere (a square lattice
// at nu = pi/4) collide at one time without end. This many events in a row at one time end it.
constexpr std::uint64_t kSameTimeEventsBase = 100'000;
constexpr std::uint64_t kSameTimeEventsPerCluster = 100;
constexpr std::uint64_t kProgressEvery = 4096;
// Re-predictions with less estimated work (candidates x log2 of the cluster size) than this
// stay serial; see bench/RESULTS.md for the measurement behind it.
constexpr double kParallelWork = 256.0;
// Pairs of clusters both at least this large split their tree search into tasks; chosen
// with BM_RepredictMergedCluster (bench/RESULTS.md): below it a pair takes microseconds.
constexpr std::uint32_t kSplitPairSize = 256;
// Clusters from this size on get their tree rebuilt top-down at each power of two.
constexpr std::uint32_t kRebuildTreeSize = 64;
// Clusters per task in the initial prediction of all clusters, and tasks per wave (a wave's
// events wait until they are pushed: 64 * 1024 clusters, 3 MB at nu = 0.078).
constexpr std::size_t kInitialChunk = 1024;
constexpr std::size_t kInitialWave = 64;
// Events reserved per particle up front: reserved pages cost nothing until written, but a
// growing queue holds its old and new copies at once. A dense square start found 4.5
// contacts per particle within the full windows, and pushes about 0.9 within the shortened
// ones (push_within_window).
constexpr std::size_t kReservedEventsPerParticle = 8;
// Near lists (see near_use): pairs of clusters both at least
// SimulationOptions::near_list_size large that move little against each other over a window
// keep the particle pairs within SimulationOptions::near_list_skin of each other; a merge extends its
// keeper's lists by the absorbed cluster's particles when it has at most kNearExtendSize of
// them (else the keeper's lists are dropped). All lists together hold at most
// kNearListEntries pairs (8 bytes each).
// A list is used for windows whose relative travel is at most this share of its skin.
constexpr double kNearTravelPerSkin = 0.25;
constexpr std::size_t kNearExtendSize = 256;
constexpr std::size_t kNearListEntries = std::size_t{4} << 20;
// A list is used only while its skin left exceeds the window's travel by this much: far
// above the round-off of coordinates up to 1e4.
constexpr double kNearMargin = 1e-7;
// After this many refreshes without a contact, look (O(M)) for a state with no relative motion.
constexpr std::uint64_t kMotionCheckEvery = 65536;
}  // namespace

const char* to_string(StopReason reason) {
  switch (reason) {
    case StopReason::done: return "done";
    case StopReason::no_more_events: return "no_more_events";
    case StopReason::stalled: return "stalled";
    case StopReason::max_events: return "max_events";
    case StopReason::size_reached: return "size_reached";
    case StopReason::max_time: return "max_time";
    case StopReason::interrupted: return "interrupted";
  }
  return "unknown";
}

struct Simulation::Engine {
  // Hot per-cluster state in one 64-byte cache line: the body origin is at `anchor` at
  // anchor_time; size 0 marks a cluster that merged into another.
  struct alignas(64) Motion {
    Vec2 anchor;
    Vec2 velocity;
    double anchor_time;
    double window_end;
    std::uint32_t size;
    std::uint32_t root;
    std::uint32_t version;
    std::uint32_t unused = 0;  // what would be padding, always 0 (as MergeRecord::unused)
  };
  static_assert(sizeof(Motion) == 64);

  // An engine sized for n particles with nothing predicted yet: load() fills in its state.
  struct Unpredicted {};
  Engine(std::size_t particles, double box_size, CollisionRule rule_, SimulationOptions options_, Unpredicted)
      : box(box_size),
        rule(rule_),
        options(std::move(options_)),
        n(particles),
        sizing(sizing_for(particles, box_size)),
        forest(n),
        cluster_of(n),
        next_member(n, kNull),
        motion(n),
        first_member(n),
        last_member(n),
        live(n),
        grid(box, target_cell_size(n), n),
        collisions_of(rule_ == CollisionRule::elastic ? n : 0, 0),  // only the elastic rule counts
        below_target(0) {
    prepare_snapshot_marks();
  }

  // Every particle its own cluster; predict_all() follows (once the caller has freed the
  // initial state, which the engine no longer needs).
  Engine(const ParticleState& initial, CollisionRule rule_, SimulationOptions options_)
      : Engine(initial.size(), initial.box_size, rule_, std::move(options_), Unpredicted{}) {
    for (std::uint32_t p = 0; p < n; ++p) {
      cluster_of[p] = p;
      first_member[p] = last_member[p] = p;
      motion[p] = {wrap(initial.position[p], box), initial.velocity[p], 0.0, 0.0, 1, p, 0};
    }
    initial_momentum = momentum();
    for (std::uint32_t p = 0; p < n; ++p) momentum_scale += initial.velocity[p].norm();
    kinetic = kinetic_energy();
    size_squared_sum = n;
    clusters_at_grid = live;
    queue.reserve(kReservedEventsPerParticle * n);
  }

  void save(ArchiveWriter& out) const {
    out.value<std::uint64_t>(n);
    out.value(box);
    out.value(rule);
    out.value(options.log_merges);
    out.value(options.first_sample_time);
    out.value(options.samples_per_decade);
    out.value(now);
    out.value(first_prediction_pending);
    SimulationCounters saved = counters;
    saved.node_pairs = node_pairs_so_far();
    out.value(saved);
    out.vector(motion);
    forest.save(out);
    out.vector(cluster_of);
    out.vector(next_member);
    out.vector(first_member);
    out.vector(last_member);
    out.value<std::uint64_t>(live);
    out.value(largest_size);
    out.value<std::uint64_t>(clusters_at_grid);
    grid.save(out);
    out.vector(queue.events());
    out.vector(collisions_of);
    out.value<std::uint64_t>(below_target);
    out.value(collision_target);
    out.vector(merges);
    out.vector(series);
    out.value(next_sample);
    out.value(sample_index);
    out.value(stop_sample);
    out.value(kinetic);
    out.value(initial_momentum);
    out.value(momentum_scale);
    out.value(validated_energy);
    out.value(since_contact);
    out.value(same_time);
  }

  void load(ArchiveReader& in) {
    in.value(options.log_merges);
    in.value(options.first_sample_time);
    in.value(options.samples_per_decade);
    in.value(now);
    in.value(first_prediction_pending);
    in.value(counters);
    scratch.node_pairs = counters.node_pairs;  // (the threads' scratches count from 0)
    in.vector(motion);
    forest.load(in);
    in.vector(cluster_of);
    in.vector(next_member);
    in.vector(first_member);
    in.vector(last_member);
    live = static_cast<std::size_t>(in.value<std::uint64_t>());
    in.value(largest_size);
    clusters_at_grid = static_cast<std::size_t>(in.value<std::uint64_t>());
    grid.load(in);
    std::vector<Event> heap;
    in.vector(heap);
    queue.restore(std::move(heap));
    queue.reserve(kReservedEventsPerParticle * n);
    in.vector(collisions_of);
    below_target = static_cast<std::size_t>(in.value<std::uint64_t>());
    in.value(collision_target);
    in.vector(merges);
    in.vector(series);
    in.value(next_sample);
    in.value(sample_index);
    in.value(stop_sample);
    in.value(kinetic);
    in.value(initial_momentum);
    in.value(momentum_scale);
    in.value(validated_energy);
    in.value(since_contact);
    in.value(same_time);
    if (!in.at_end()) throw ArchiveError("trailing bytes after the state");
    if (first_prediction_pending && queue.size() != 0) throw ArchiveError("events saved before the first prediction is whole");
    if (motion.size() != n || cluster_of.size() != n || next_member.size() != n || first_member.size() != n ||
        last_member.size() != n ||
        collisions_of.size() != (rule == CollisionRule::elastic ? n : 0) || live == 0 || live > n)
      throw ArchiveError("inconsistent sizes");
    // Indices that the event loop follows without checks must be in range.
    for (std::uint32_t p = 0; p < n; ++p) {
      if (cluster_of[p] >= n || (next_member[p] != kNull && next_member[p] >= n))
        throw ArchiveError("bad particle record");
      const Motion& m = motion[p];
      if (m.size != 0 && (m.root >= forest.node_count() || first_member[p] >= n || last_member[p] >= n))
        throw ArchiveError("bad cluster record");
    }
    // Each cluster's member list holds its size in particles, each of them its own, ending at
    // its last member, and its tree holds as many leaves, each of them its own (a walk down
    // it ends: heights fall along child links, as forest.load() checked; O(N) for all):
    // what merges and searches rely on. Speeds as the constructor checks them.
    std::uint64_t members = 0;
    std::vector<std::uint32_t> stack;
    for (std::uint32_t c = 0; c < n; ++c) {
      const Motion& m = motion[c];
      if (m.size == 0) continue;
      if (!supported_speed_component(m.velocity.x()) || !supported_speed_component(m.velocity.y()) ||
          !std::isfinite(m.anchor.x()) || !std::isfinite(m.anchor.y()) || !std::isfinite(m.anchor_time) ||
          forest.node(m.root).parent != kNull)
        throw ArchiveError("bad cluster record");
      std::uint32_t p = first_member[c], count = 1;
      for (;; p = next_member[p], ++count) {
        if (cluster_of[p] != c || count > m.size) throw ArchiveError("bad member list");
        if (next_member[p] == kNull) break;
      }
      if (count != m.size || p != last_member[c]) throw ArchiveError("bad member list");
      // (A root that forest.load() did not check, a free node, is caught by the bounds: a
      // tree of S leaves has 2 S - 1 nodes.)
      std::uint32_t leaves = 0;
      std::uint64_t visited = 0;
      stack.assign(1, m.root);
      while (!stack.empty()) {
        const std::uint32_t k = stack.back();
        stack.pop_back();
        if (k >= forest.node_count() || ++visited > 2 * std::uint64_t{m.size}) throw ArchiveError("bad cluster tree");
        if (forest.is_leaf(k)) {
          if (cluster_of[k] != c || ++leaves > m.size) throw ArchiveError("bad cluster tree");
        } else {
          stack.push_back(forest.node(k).child1);
          stack.push_back(forest.node(k).child2);
        }
      }
      if (leaves != m.size) throw ArchiveError("bad cluster tree");
      members += count;
    }
    if (members != n) throw ArchiveError("bad member list");
    // The sampling goes on from where it was: one sample per index taken, none before now's
    // (a damaged index sampled 2^31 times before the next event).
    if (sample_index < 0 || static_cast<std::size_t>(sample_index) > series.size() || !std::isfinite(next_sample) ||
        !(next_sample >= 0.0))  // (0 before the aggregation's sampling begins)
      throw ArchiveError("bad sampling state");
    for (const Event& e : queue.events()) {
      const bool contact = e.kind == EventKind::contact;
      if ((!contact && e.kind != EventKind::refresh) || e.cluster_a >= n ||
          (contact && (e.cluster_b >= n || e.particle_a >= n || e.particle_b >= n)) ||
          (!contact && (e.refresh_a || e.refresh_b || e.cluster_b != kNull)) || std::isnan(e.time))
        throw ArchiveError("bad event");
    }
    size_squared_sum = 0;  // derived, not saved: the sum of the squared cluster sizes
    for (const Motion& m : motion) size_squared_sum += std::uint64_t{m.size} * m.size;
    // The snapshot values this run has passed were taken before the state was saved: a run
    // that continues takes only the later ones.
    if (!series.empty()) skip_passed_snapshot_marks();
  }

  double target_cell_size(std::size_t clusters) const {
    const double spacing = box / std::sqrt(static_cast<double>(std::max<std::size_t>(clusters, 1)));
    return std::max(kMinCellSize, sizing.cells_per_spacing * spacing);
  }

  // Cluster c's body origin now (unwrapped).
  Vec2 origin_now(std::uint32_t c) const { return motion[c].anchor + motion[c].velocity * (now - motion[c].anchor_time); }

  Vec2 position_of(std::uint32_t p) const { return origin_now(cluster_of[p]) + forest.offset(p); }

  void anchor(std::uint32_t c) {
    Motion& m = motion[c];
    m.anchor = wrap(origin_now(c), box);
    m.anchor_time = now;
  }

  // Boxes swept over [from, to] by the nodes of c's tree no larger than a cell.
  void footprint(std::uint32_t c, double from, double to) { footprint_into(c, from, to, boxes, stack); }

  void footprint_into(std::uint32_t c, double from, double to, std::vector<Box>& boxes,
                      std::vector<std::uint32_t>& stack) const {
    const Motion& m = motion[c];
    const Vec2 origin = m.anchor + m.velocity * (from - m.anchor_time);
    const Vec2 sweep = std::isfinite(to) ? Vec2(m.velocity * (to - from)) : Vec2(Vec2::Zero());
    const double cell = grid.cell_size();
    boxes.clear();
    stack.clear();
    stack.push_back(motion[c].root);
    while (!stack.empty()) {
      const std::uint32_t node = stack.back();
      stack.pop_back();
      const ClusterForest::Node& nd = forest.node(node);
      if (forest.is_leaf(node) || nd.radius <= cell) {
        const Vec2 start = origin + nd.centre;
        const Vec2 end = start + sweep;
        const Vec2 r = Vec2::Constant(nd.radius);
        boxes.push_back({start.cwiseMin(end) - r, start.cwiseMax(end) + r});
      } else {
        stack.push_back(nd.child2);
        stack.push_back(nd.child1);
      }
    }
  }

  void open_window(std::uint32_t c) {
    Motion& m = motion[c];
    const double speed = m.velocity.norm();
    m.window_end = speed > 0.0 ? now + sizing.window_cells * grid.cell_size() / speed : kNever;
    footprint(c, now, m.window_end);
    if (grid.contains(c)) grid.remove(c);
    grid.insert(c, boxes);
  }

  // Re-predicts the clusters of `changed` (all anchored at `now`, versions bumped): opens
  // their windows, then predicts each against the candidates that share a cell, each
  // unordered pair once. The set of events pushed does not depend on the order of the
  // pushes (the queue's order is total), so neither does anything that follows.
  void repredict(std::span<const std::uint32_t> changed) {
    for (const std::uint32_t c : changed) open_window(c);
    // changed holds one cluster (a merge, a refresh) or two (an elastic collision).
    const auto in_batch = [&](std::uint32_t b) { return std::find(changed.begin(), changed.end(), b) != changed.end(); };
    for (const std::uint32_t a : changed) {
      ++counters.predictions;
      if (changed.size() > 1) footprint(a, now, motion[a].window_end);  // else still in boxes
      candidates.clear();
      grid.query(boxes, candidates, a);
      std::erase_if(candidates, [&](std::uint32_t b) {
        return b < a && in_batch(b);  // the query leaves a itself out
      });
      found_contacts.clear();
      predict_candidates(a);
      motion[a].window_end = shortened_window_end(a, earliest_of(found_contacts));
      push_within_window(a, found_contacts);
    }
  }

  static double earliest_of(std::span<const Event> contacts) {
    double earliest = kNever;
    for (const Event& e : contacts) earliest = std::min(earliest, e.time);
    return earliest;
  }

  // A cluster with a contact soon gets a window of a few times that delay: the refresh then
  // comes soon after the contact, instead of a whole cell's flight later, so stale refreshes
  // do not pile up in dense gases (at nu = 0.78 they were 90 % of the memory). Shrinking is
  // safe: the swept boxes already in the grid cover the shorter window, and pairs predicted
  // over the longer one found real contacts.
  double shortened_window_end(std::uint32_t a, double earliest) const {
    if (earliest == kNever) return motion[a].window_end;
    return std::min(motion[a].window_end, now + kWindowPerContactDelay * (earliest - now));
  }

  // Pushes the contacts of `a` that come no later than its (shortened) window's end. Those
  // after it are left out, and that is exact: `a` is refreshed at its window's end, before
  // such a contact, or merges before that, and either way is re-predicted. Take the last
  // window opening of the pair before its first contact t*: the other cluster's window then
  // holds t* (else it would reopen before t*), so that opening's prediction finds t*; and
  // t* is within the opener's shortened window (else it would reopen again before t*), so
  // the contact is pushed there. Leaving them out keeps the queue to the contacts that come
  // soon: a dense start found 4.5 per particle within the full windows.
  //
  // The earliest of them (first in the queue's order) carries a's refresh (see
  // carry_refresh()); with none, the refresh is pushed now.
  void push_within_window(std::uint32_t a, std::span<Event> contacts) {
    Event* earliest = nullptr;
    for (Event& e : contacts) {
      if (e.time <= motion[a].window_end && (earliest == nullptr || precedes(e, *earliest))) earliest = &e;
    }
    if (earliest == nullptr) {
      push_refresh(a);
    } else {
      carry_refresh(*earliest, a);
    }
    for (const Event& e : contacts) {
      if (e.time <= motion[a].window_end) queue.push(e);
    }
  }

  // A cluster's refresh rides on its earliest contact instead of waiting in the queue from
  // the start (a dense start held one per cluster, 32 MB at N = 10^6, nearly all of them
  // stale before they came due). When the contact comes due live, the cluster merges (or
  // collides) and is re-predicted anyway; when it comes due stale and the cluster is
  // unchanged (same version: same window), for_each_carried_refresh() finds it and the refresh is pushed, whose time
  // (the window's end) is no earlier than the contact's. Either way the refresh is in the
  // queue before its time, so the events that come due are the same as with the refresh
  // pushed at once.
  void carry_refresh(Event& e, std::uint32_t c) {
    if (e.cluster_a == c) {
      e.refresh_a = 1;
    } else {
      e.refresh_b = 1;
    }
  }

  // The refreshes a stale contact carries for clusters still unchanged since it was
  // predicted (calls f(cluster) for each).
  template <class F>
  void for_each_carried_refresh(const Event& e, F&& f) const {
    if (e.refresh_a && motion[e.cluster_a].size != 0 && (motion[e.cluster_a].version & kVersionMaskA) == e.version_a) {
      f(e.cluster_a);
    }
    if (e.refresh_b && motion[e.cluster_b].size != 0 && (motion[e.cluster_b].version & kVersionMask) == e.version_b) {
      f(e.cluster_b);
    }
  }
  bool carries_live_refresh(const Event& e) const {
    bool any = false;
    for_each_carried_refresh(e, [&](std::uint32_t) { any = true; });
    return any;
  }

  void push_refresh(std::uint32_t a) {
    if (std::isfinite(motion[a].window_end)) {
      queue.push({motion[a].window_end, a, kNull, kNull, kNull, motion[a].version & kVersionMaskA, 0, 0, 0, EventKind::refresh});
    }
  }

  // Narrow phase of `a` against every cluster in `candidates`. Each candidate writes its own
  // result slot; pushes follow serially in slot order. Small batches stay on this thread: a
  // task costs microseconds, a single-particle pair tens of nanoseconds.
  void predict_candidates(std::uint32_t a) {
    const std::size_t k = candidates.size();
    counters.candidate_pairs += k;
    // Gather, then predict: the candidates' cache lines are fetched together instead of one
    // miss after another (the serial loop is bound by memory latency).
    for (const std::uint32_t b : candidates) __builtin_prefetch(&motion[b]);
    // Then their roots, which the narrow phase reads first (waiting here for the first
    // motion only, the others arriving meanwhile).
    for (const std::uint32_t b : candidates) forest.prefetch(motion[b].root);
    const double work = static_cast<double>(k) * std::log2(2.0 + motion[a].size);
    const std::size_t entries_before = near_entries;
    if (parallel && k >= 2 && work >= kParallelWork) {
      const auto t0 = std::chrono::steady_clock::now();
      slots.resize(k);
      // Near lists are found on this thread, built and read in parallel, and the new ones
      // kept here, in candidate order.
      for (std::size_t i = 0; i < k; ++i) slots[i].use = near_use(a, candidates[i], entries_before);
      tbb::parallel_for(tbb::blocked_range<std::size_t>(0, k, 1), [&](const tbb::blocked_range<std::size_t>& r) {
        NarrowPhaseScratch& local = thread_scratch.local();
        for (std::size_t i = r.begin(); i != r.end(); ++i) {
          const std::uint32_t b = candidates[i];
          Slot& slot = slots[i];
          if (slot.use.build) {
            slot.built = build_near_list(a, b, slot.use.reference, local.heap);
            slot.use.list = &slot.built;
          }
          slot.found = slot.use.list != nullptr ? scan_near_list(a, b, *slot.use.list, local, slot.event)
                                                : predict_pair(a, b, local, slot.event);
        }
      });
      for (std::size_t i = 0; i < k; ++i) {
        if (slots[i].use.build) keep_near_list(a, candidates[i], std::move(slots[i].built));
        if (slots[i].found) found_contacts.push_back(slots[i].event);
      }
      parallel_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      ++counters.parallel_predictions;
      return;
    }
    Event e;
    for (const std::uint32_t b : candidates) {
      const NearUse use = near_use(a, b, entries_before);
      const NearList* list = use.build ? keep_near_list(a, b, build_near_list(a, b, use.reference, near_stack)) : use.list;
      if (list != nullptr ? scan_near_list(a, b, *list, scratch, e) : predict_pair(a, b, scratch, e)) {
        found_contacts.push_back(e);
      }
    }
  }

  // --- near lists ------------------------------------------------------------------------
  // Two large clusters that nearly rest against each other (interpenetrating, in a dense
  // scene) are searched again whenever either merges, and every such tree search goes down
  // to the leaves, since the circles of all their levels overlap. A near list holds the
  // particle pairs (one of each) within a skin of each other, and while their relative
  // displacement since then stays within that skin, no other pair can touch: the first
  // contact is the earliest over the list, computed as the tree search computes it (same
  // image, same arithmetic, same order of ties), so the events are the same bit for bit.
  // Invariant: every pair of particles of lo and hi not listed is farther apart than
  // 1 + budget - |d(t) - reference|, d(t) being hi's body origin minus lo's (nearest image).
  struct NearList {
    Vec2 reference;
    double budget;
    std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;  // (particle of lo, of hi)
  };

  static std::uint64_t near_key(std::uint32_t a, std::uint32_t b) {
    return (std::uint64_t{std::min(a, b)} << 32) | std::max(a, b);
  }
  Vec2 origin_offset(std::uint32_t lo, std::uint32_t hi) const {
    return minimum_image(Vec2(origin_now(hi) - origin_now(lo)), box);
  }

  // What is left of a list's skin when the pair's origin offset is d.
  double skin_left(const NearList& list, const Vec2& d) const {
    return list.budget - minimum_image(Vec2(d - list.reference), box).norm();
  }

  void drop_near_list(std::uint32_t a, std::uint32_t b) {
    const auto it = near_lists.find(near_key(a, b));
    if (it == near_lists.end()) return;
    near_entries -= it->second.pairs.size();
    near_lists.erase(it);
    for (const auto& [c, other] : {std::pair{a, b}, std::pair{b, a}}) {
      auto partners = near_partners.find(c);
      std::erase(partners->second, other);
      if (partners->second.empty()) near_partners.erase(partners);
    }
  }
  void drop_near_lists_of(std::uint32_t c) {
    const auto it = near_partners.find(c);
    if (it == near_partners.end()) return;
    const std::vector<std::uint32_t> partners = it->second;
    for (const std::uint32_t h : partners) drop_near_list(c, h);
  }

  // How a pair's prediction uses near lists: through the list it has, through one to build
  // from `reference` (its origin offset now), or not at all.
  struct NearUse {
    const NearList* list = nullptr;
    bool build = false;
    Vec2 reference = Vec2::Zero();
  };

  // The near list that gives a and b's first contact from now, or the one to build when it
  // is missing or used up (dropped here), or none for a pair that keeps none. New lists are
  // refused once the lists held `entries_before` (at the start of this re-prediction, so
  // that building the lists on one thread or on several decides the same) reach the cap.
  // Counts the pairs the scan of an existing list will test.
  NearUse near_use(std::uint32_t a, std::uint32_t b, std::size_t entries_before) {
    if (options.near_list_size == 0 || std::min(motion[a].size, motion[b].size) < options.near_list_size) return {};
    const PairFrame frame = pair_frame(a, b);
    const double travel = frame.u.norm() * frame.horizon;
    if (!(travel <= kNearTravelPerSkin * options.near_list_skin)) return {};
    const std::uint32_t lo = std::min(a, b), hi = std::max(a, b);
    const Vec2 d = origin_offset(lo, hi);
    const auto it = near_lists.find(near_key(lo, hi));
    if (it != near_lists.end()) {
      if (skin_left(it->second, d) - travel >= kNearMargin) {
        counters.near_list_pairs += it->second.pairs.size();
        return {&it->second, false, d};
      }
      drop_near_list(lo, hi);
    }
    if (entries_before >= kNearListEntries) return {};
    return {nullptr, true, d};
  }

  // The particle pairs of a and b within the skin of each other at origin offset
  // `reference` (hi's minus lo's). Reads only: may run on any thread.
  NearList build_near_list(std::uint32_t a, std::uint32_t b, const Vec2& reference,
                           std::vector<NarrowPhaseScratch::NodePair>& stack) const {
    NearList list{reference, options.near_list_skin, {}};
    near_pairs(forest, motion[std::min(a, b)].root, motion[std::max(a, b)].root, reference, options.near_list_skin, box,
               list.pairs, stack);
    return list;
  }

  // Keeps a list just built for a and b, and counts the pairs its scan tests.
  const NearList* keep_near_list(std::uint32_t a, std::uint32_t b, NearList&& list) {
    const std::uint32_t lo = std::min(a, b), hi = std::max(a, b);
    near_entries += list.pairs.size();
    ++counters.near_lists_built;
    counters.near_list_pairs += list.pairs.size();
    const auto it = near_lists.emplace(near_key(lo, hi), std::move(list)).first;
    near_partners[lo].push_back(hi);
    near_partners[hi].push_back(lo);
    return &it->second;
  }

  // The first contact of a and b from now over their near list, as predict_pair() finds it:
  // B's origin relative to A's, each pair in the image the root pairs give it (its nearest),
  // r = (shift + centre_b) - centre_a, ties in the order of the tree search. Reads only.
  bool scan_near_list(std::uint32_t a, std::uint32_t b, const NearList& list, NarrowPhaseScratch& work,
                      Event& out) const {
    const auto [horizon, u, offset] = pair_frame(a, b);
    Contact best;
    best.time = horizon;
    bool found = false;
    const bool a_is_lo = a < b;
    for (const auto& [p_lo, p_hi] : list.pairs) {
      const std::uint32_t pa = a_is_lo ? p_lo : p_hi, pb = a_is_lo ? p_hi : p_lo;
      const Vec2 ca = forest.offset(pa), cb = forest.offset(pb);
      const Vec2 v = offset + cb - ca;
      const Vec2 shift = offset + Vec2(-std::nearbyint(v.x() / box) * box, -std::nearbyint(v.y() / box) * box);
      const Contact c{contact_time(Vec2(shift + cb - ca), u), pa, pb};
      if (c.time <= best.time && (!found || earlier(c, best))) {  // as the tree search
        best = c;
        found = true;
      }
    }
    if (found) out = contact_event(a, b, best);
    if (options.validate_every != 0) {  // validation mode: the tree search it replaces
      Event tree;
      const bool tree_found = predict_pair(a, b, work, tree);
      if (tree_found != found || (found && (tree.time != out.time || tree.particle_a != out.particle_a ||
                                            tree.particle_b != out.particle_b))) {
        throw std::logic_error("near list of clusters " + std::to_string(a) + " and " + std::to_string(b) +
                               " disagrees with the tree search at time " + std::to_string(now));
      }
    }
    return found;
  }

  // After `other` merged into `keeper` (its particles `moved`, now in keeper's frame): other's
  // lists go; keeper's take the moved particles' near pairs within the skin left, from a
  // new reference, or go when the absorbed cluster is large.
  void merge_near_lists(std::uint32_t keeper, std::uint32_t other, std::span<const std::uint32_t> moved) {
    if (near_lists.empty()) return;
    drop_near_lists_of(other);
    const auto it = near_partners.find(keeper);
    if (it == near_partners.end()) return;
    if (moved.size() > kNearExtendSize) {
      drop_near_lists_of(keeper);
      return;
    }
    const std::vector<std::uint32_t> partners = it->second;
    for (const std::uint32_t h : partners) {
      const std::uint32_t lo = std::min(keeper, h), hi = std::max(keeper, h);
      NearList& list = near_lists.at(near_key(lo, hi));
      const Vec2 d = origin_offset(lo, hi);
      const double budget = skin_left(list, d);
      if (budget < kNearTravelPerSkin * options.near_list_skin) {
        drop_near_list(lo, hi);
        continue;
      }
      list.reference = d;
      list.budget = budget;
      const Vec2 offset = keeper == lo ? d : Vec2(-d);  // h's origin relative to keeper's
      const std::size_t before = list.pairs.size();
      for (const std::uint32_t p : moved) {
        near_found.clear();
        near_pairs(forest, p, motion[h].root, offset, budget, box, near_found, near_stack);
        for (const auto& [x, y] : near_found) list.pairs.push_back(keeper == lo ? std::pair{x, y} : std::pair{y, x});
      }
      near_entries += list.pairs.size() - before;
    }
  }

  void drop_all_near_lists() {
    near_lists = {};
    near_partners = {};
    near_entries = 0;
  }

  // A pair's search from now: the time both windows leave, b's velocity relative to a's, and
  // b's body origin relative to a's (nearest image).
  struct PairFrame {
    double horizon;
    Vec2 u;
    Vec2 offset;
  };
  PairFrame pair_frame(std::uint32_t a, std::uint32_t b) const {
    const Motion& ma = motion[a];
    const Motion& mb = motion[b];
    return {std::max(0.0, std::min(ma.window_end, mb.window_end) - now), Vec2(mb.velocity - ma.velocity),
            minimum_image(Vec2(origin_now(b) - ma.anchor), box)};
  }

  // The first contact of a and b from `now` within both windows, as an event. Reads only.
  bool predict_pair(std::uint32_t a, std::uint32_t b, NarrowPhaseScratch& work, Event& out) const {
    const Motion& ma = motion[a];
    const Motion& mb = motion[b];
    const auto [horizon, u, offset] = pair_frame(a, b);
    Contact contact;
    // Two single particles whose relative path is shorter than half the box can meet only
    // in the nearest image: solve directly, without the tree machinery. (A single
    // particle's body offset is zero.) Otherwise the general narrow phase.
    const double reach = 0.5 * box - 1.0;  // how far the relative path may go
    if (ma.size == 1 && mb.size == 1 && reach > 0.0 && u.squaredNorm() * horizon * horizon < reach * reach) {
      const double t = contact_time(offset, u);
      if (t <= horizon) contact = {t, a, b};
    } else if (std::min(ma.size, mb.size) >= kSplitPairSize) {
      contact = first_contact_split(forest, ma.root, mb.root, offset, u, horizon, box, thread_scratch);
    } else {
      contact = first_contact(forest, ma.root, mb.root, offset, u, horizon, box, work);
    }
    if (!contact.found()) return false;
    out = contact_event(a, b, contact);
    return true;
  }

  // The event of a contact found from `now` between a (the contact's particle_a) and b.
  Event contact_event(std::uint32_t a, std::uint32_t b, const Contact& contact) const {
    const bool a_first = a < b;
    const std::uint32_t lo = a_first ? a : b, hi = a_first ? b : a;
    return {now + contact.time, lo, hi, a_first ? contact.particle_a : contact.particle_b,
            a_first ? contact.particle_b : contact.particle_a, motion[lo].version & kVersionMaskA,
            0, 0, motion[hi].version & kVersionMask, EventKind::contact};
  }

  // Every cluster against every candidate at once (the start of a phase), in two passes.
  // The first finds each cluster's earliest contact over all its candidates and shortens its
  // window (as repredict() does); the second predicts each pair once over the shortened
  // windows, so only contacts within both are pushed (exact, see push_within_window()): a
  // dense start found 4.5 contacts per particle within the full windows. Both passes run in
  // fixed chunks of clusters; the second's events are pushed in chunk order, in waves of
  // kInitialWave chunks, each pushed before the next is predicted, instead of holding every
  // initial event beside the queue at once.
  // An interrupt (SimulationOptions::interrupt) stops it between two waves of either pass:
  // the events pushed are dropped and first_prediction_pending stays set, so that the next
  // phase (or the state saved, then loaded) predicts everything again, the same way.
  void predict_all() {
    first_prediction_pending = true;
    for (std::uint32_t c = 0; c < n; ++c) open_window(c);
    const auto t0 = std::chrono::steady_clock::now();
    const std::size_t chunks = (n + kInitialChunk - 1) / kInitialChunk;
    // Calls visit(chunk, a, candidates of a, scratch) for every cluster a, chunks [from, to).
    const auto for_each_cluster = [&](std::size_t from, std::size_t to, auto&& visit) {
      tbb::parallel_for(tbb::blocked_range<std::size_t>(from, to, 1), [&](const tbb::blocked_range<std::size_t>& r) {
        NarrowPhaseScratch& local = thread_scratch.local();
        std::vector<std::uint32_t> found;
        std::vector<Box> own;
        std::vector<std::uint32_t> own_stack;
        for (std::size_t chunk = r.begin(); chunk != r.end(); ++chunk) {
          const auto first = static_cast<std::uint32_t>(chunk * kInitialChunk);
          const auto last = static_cast<std::uint32_t>(std::min<std::size_t>(n, first + kInitialChunk));
          for (std::uint32_t a = first; a < last; ++a) {
            footprint_into(a, now, motion[a].window_end, own, own_stack);
            found.clear();
            grid.query(own, found, a);
            visit(chunk, a, std::span<const std::uint32_t>(found), local);
          }
        }
      });
    };
    // Progress between waves (at N = 10^7 the two passes take tens of seconds).
    const auto report = [&](int pass, std::size_t chunks_done) {
      if (!options.progress) return;
      Progress p;
      p.phase = rule == CollisionRule::sticking ? "aggregate" : "thermalize";
      p.time = now;
      p.clusters = n;
      p.predicted = std::min<std::size_t>(n, chunks_done * kInitialChunk);
      p.pass = pass;
      p.passes = 2;
      options.progress(p);
    };
    {
      // Pass 1 reads every window, so the shortened ends wait here until it is done. (In
      // waves too, for the progress reports only.)
      std::vector<double> window_end(n);
      for (std::size_t wave = 0; wave < chunks; wave += kInitialWave) {
        const std::size_t wave_end = std::min(chunks, wave + kInitialWave);
        for_each_cluster(wave, wave_end, [&](std::size_t, std::uint32_t a, std::span<const std::uint32_t> found,
                                             NarrowPhaseScratch& local) {
          double earliest = kNever;
          Event e;
          for (const std::uint32_t b : found) {
            if (predict_pair(a, b, local, e)) earliest = std::min(earliest, e.time);
          }
          window_end[a] = shortened_window_end(a, earliest);
        });
        report(1, wave_end);
        if (options.interrupt_requested()) return;
      }
      for (std::uint32_t c = 0; c < n; ++c) motion[c].window_end = window_end[c];
    }
    // The grid again, from the shortened windows' boxes, in fresh arrays: a dense start's
    // full windows held 6.2 entries a cluster (99 MB at N = 10^6), the shortened ones fewer.
    grid.reset(target_cell_size(n));  // the same cells (not the cell size, which rounds)
    for (std::uint32_t c = 0; c < n; ++c) {
      footprint(c, now, motion[c].window_end);
      grid.insert(c, boxes);
    }
    std::vector<std::vector<Event>> events(std::min(chunks, kInitialWave));
    for (std::size_t wave = 0; wave < chunks; wave += kInitialWave) {
      const std::size_t wave_end = std::min(chunks, wave + kInitialWave);
      for (std::size_t chunk = wave; chunk < wave_end; ++chunk) events[chunk - wave].clear();
      for_each_cluster(wave, wave_end, [&](std::size_t chunk, std::uint32_t a, std::span<const std::uint32_t> found,
                                           NarrowPhaseScratch& local) {
        Event e;
        for (const std::uint32_t b : found) {
          if (b > a && predict_pair(a, b, local, e)) events[chunk - wave].push_back(e);
        }
      });
      for (std::size_t chunk = wave; chunk < wave_end; ++chunk) {
        for (const Event& e : events[chunk - wave]) queue.push(e);
      }
      report(2, wave_end);
      if (options.interrupt_requested()) {
        queue.clear();
        return;
      }
    }
    attach_initial_refreshes();
    first_prediction_pending = false;
    counters.predictions += n;
    parallel_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }

  // After the initial pushes: each cluster's earliest contact in the queue carries its
  // refresh (the flags are not part of the order, so the heap stays a heap); a cluster with
  // none gets its refresh pushed.
  void attach_initial_refreshes() {
    std::vector<std::uint32_t> earliest(n, kNull);  // index into the queue as stored
    for (std::uint32_t i = 0; i < queue.size(); ++i) {
      const Event& e = queue.stored(i);
      if (e.kind != EventKind::contact) continue;
      for (const std::uint32_t c : {e.cluster_a, e.cluster_b}) {
        if (earliest[c] == kNull || precedes(e, queue.stored(earliest[c]))) earliest[c] = i;
      }
    }
    for (std::uint32_t c = 0; c < n; ++c) {
      if (earliest[c] != kNull) queue.modify_unordered(earliest[c], [&](Event& e) { carry_refresh(e, c); });
    }
    for (std::uint32_t c = 0; c < n; ++c) {
      if (earliest[c] == kNull) push_refresh(c);
    }
  }

  bool stale(const Event& e) const {
    if (motion[e.cluster_a].size == 0 || (motion[e.cluster_a].version & kVersionMaskA) != e.version_a) return true;
    if (e.kind == EventKind::refresh) return false;
    return motion[e.cluster_b].size == 0 || (motion[e.cluster_b].version & kVersionMask) != e.version_b;
  }

  void collide_elastically(const Event& e) {
    const std::uint32_t a = e.cluster_a, b = e.cluster_b;
    anchor(a);
    anchor(b);
    const Vec2 d = minimum_image(Vec2(position_of(e.particle_b) - position_of(e.particle_a)), box);
    const Vec2 normal = d / d.norm();
    const Vec2 delta = (motion[a].velocity - motion[b].velocity).dot(normal) * normal;
    motion[a].velocity -= delta;
    motion[b].velocity += delta;
    ++motion[a].version;
    ++motion[b].version;
    ++counters.elastic_collisions;
    for (const std::uint32_t p : {e.particle_a, e.particle_b}) {
      if (++collisions_of[p] == collision_target) --below_target;
    }
    const std::uint32_t changed[2] = {a, b};
    repredict(changed);
  }

  void merge(const Event& e) {
    const std::uint32_t a = e.cluster_a, b = e.cluster_b;
    anchor(a);
    anchor(b);
    // Keep the larger cluster's frame (the lower id when equal).
    const bool keep_a = motion[a].size >= motion[b].size;
    const std::uint32_t keeper = keep_a ? a : b, other = keep_a ? b : a;
    const std::uint32_t p_keep = keep_a ? e.particle_a : e.particle_b;
    const std::uint32_t p_other = keep_a ? e.particle_b : e.particle_a;
    // Place the other body frame so that the touching pair is adjacent in body coordinates.
    const Vec2 d = minimum_image(Vec2(position_of(p_other) - position_of(p_keep)), box);
    const Vec2 shift = forest.offset(p_keep) + d - forest.offset(p_other);
    moved.clear();
    for (std::uint32_t p = first_member[other]; p != kNull; p = next_member[p]) {
      cluster_of[p] = keeper;
      if (moved.size() <= kNearExtendSize) moved.push_back(p);
    }
    next_member[last_member[keeper]] = first_member[other];
    last_member[keeper] = last_member[other];
    motion[keeper].root = forest.merge(motion[keeper].root, motion[other].root, shift);
    merge_near_lists(keeper, other, moved);

    const double mk = motion[keeper].size, mo = motion[other].size;
    // (a + b)^2 = a^2 + b^2 + 2ab: exact in 64 bits, since the sum is at most N^2 < 2^64.
    size_squared_sum += 2 * std::uint64_t{motion[keeper].size} * motion[other].size;
    const Vec2 relative = motion[other].velocity - motion[keeper].velocity;
    kinetic -= 0.5 * (mk * mo / (mk + mo)) * relative.squaredNorm();
    motion[keeper].velocity = (mk * motion[keeper].velocity + mo * motion[other].velocity) / (mk + mo);
    const std::uint32_t size_before = motion[keeper].size;
    motion[keeper].size += motion[other].size;
    largest_size = std::max(largest_size, motion[keeper].size);
    // A tree grown by insertions is rebuilt whenever its cluster passes a power of two:
    // each particle's cluster does so at most log2 N times, at O(log S) a particle each,
    // O(N log^2 N) in all (as for the insertions of merges). The contacts found never
    // depend on the tree's shape; its search does.
    if (motion[keeper].size >= kRebuildTreeSize && std::bit_width(motion[keeper].size) > std::bit_width(size_before)) {
      motion[keeper].root = forest.rebuild(motion[keeper].root);
    }
    motion[other].size = 0;
    ++motion[keeper].version;
    ++motion[other].version;
    grid.remove(other);
    --live;
    ++counters.merges;
    if (options.log_merges) {
      merges.push_back({now, e.particle_a, e.particle_b, motion[keeper].size});
    }
    if (live <= clusters_at_grid / 2) rebuild_grid();
    const std::uint32_t changed[1] = {keeper};
    repredict(changed);
  }

  // At each halving of the number of clusters: the queue drops its stale events that carry
  // no refresh still needed, and the pages they held (the dense start's queue is the
  // largest it gets, and its pages would otherwise stay resident to the end); then the grid
  // is rebuilt for the current number of clusters if that makes its cells larger. Windows
  // stay as they are.
  void rebuild_grid() {
    clusters_at_grid = live;
    counters.dropped_stale_events +=
        queue.drop_stale([this](const Event& e) { return stale(e) && !carries_live_refresh(e); });
    const double cell = target_cell_size(live);
    if (cell <= grid.cell_size()) return;
    ++counters.grid_rebuilds;
    grid.reset(cell);
    for (std::uint32_t c = 0; c < n; ++c) {
      if (motion[c].size == 0) continue;
      footprint(c, now, motion[c].window_end);
      grid.insert(c, boxes);
    }
  }

  void record_sample(double t) {
    // The running kinetic energy loses about an ulp of the initial energy at each merge, which
    // the last samples of a run would show as noise (a run to one cluster ended at
    // -3.3e-16 a particle, where the sum over its clusters gives about 1e-34). Once few clusters
    // are left it is summed again from them: O(N) at each of the last samples only.
    if (live <= kExactKineticClusters) kinetic = kinetic_energy();
    series.push_back({.time = t,
                      .clusters = static_cast<std::uint32_t>(live),
                      .mean_cluster_size = static_cast<double>(n) / static_cast<double>(live),
                      .weight_average_cluster_size = static_cast<double>(size_squared_sum) / static_cast<double>(n),
                      .kinetic_energy_per_particle = kinetic / static_cast<double>(n)});
  }

  // Snapshot values in the order they are reached: cluster counts descending (clamped to N,
  // each once), times ascending. Only the aggregation takes snapshots.
  void prepare_snapshot_marks() {
    cluster_marks.clear();
    time_marks.clear();
    if (rule != CollisionRule::sticking || !options.snapshot) return;
    for (const std::uint32_t c : options.snapshot_clusters) {
      cluster_marks.push_back(static_cast<std::uint32_t>(std::min<std::size_t>(c, n)));
    }
    std::sort(cluster_marks.begin(), cluster_marks.end(), std::greater<>());
    cluster_marks.erase(std::unique(cluster_marks.begin(), cluster_marks.end()), cluster_marks.end());
    time_marks = options.snapshot_times;
    std::sort(time_marks.begin(), time_marks.end());
    time_marks.erase(std::unique(time_marks.begin(), time_marks.end()), time_marks.end());
    next_cluster_mark = next_time_mark = 0;
    update_snapshot_thresholds();
  }

  void skip_passed_snapshot_marks() {
    while (next_cluster_mark < cluster_marks.size() && live <= cluster_marks[next_cluster_mark]) ++next_cluster_mark;
    while (next_time_mark < time_marks.size() && time_marks[next_time_mark] <= now) ++next_time_mark;
    update_snapshot_thresholds();
  }

  // The per-event tests compare with these: live <= cluster_threshold, next event time >
  // time_threshold. 0 and infinity when nothing is left (a time beyond max_time is never reached).
  void update_snapshot_thresholds() {
    cluster_threshold = next_cluster_mark < cluster_marks.size() ? cluster_marks[next_cluster_mark] : 0;
    time_threshold = next_time_mark < time_marks.size() && time_marks[next_time_mark] <= options.max_time
                         ? time_marks[next_time_mark]
                         : kNever;
  }

  void take_snapshot(Snapshot::Trigger trigger, std::uint32_t requested_clusters, double requested_time) {
    Snapshot s;
    s.trigger = trigger;
    s.requested_clusters = requested_clusters;
    s.requested_time = requested_time;
    s.time = now;
    s.clusters = live;
    s.state = state_now();
    s.cluster_of = cluster_of;
    options.snapshot(s);
  }

  // Every cluster-count value the current count has reached (after a merge, or at the start).
  void take_cluster_snapshots() {
    while (next_cluster_mark < cluster_marks.size() && live <= cluster_marks[next_cluster_mark]) {
      take_snapshot(Snapshot::Trigger::clusters, cluster_marks[next_cluster_mark], 0.0);
      ++next_cluster_mark;
    }
    update_snapshot_thresholds();
  }

  // Every time value before the next event (and not beyond max_time): the state is then the
  // free flight from the last event, taken at that time without changing the run.
  void take_time_snapshots(double next_event) {
    const double event_time = now;
    while (next_time_mark < time_marks.size() && time_marks[next_time_mark] < next_event &&
           time_marks[next_time_mark] <= options.max_time) {
      now = std::max(event_time, time_marks[next_time_mark]);
      take_snapshot(Snapshot::Trigger::time, 0, time_marks[next_time_mark]);
      ++next_time_mark;
    }
    now = event_time;
    update_snapshot_thresholds();
  }

  ParticleState state_now() const {
    ParticleState s;
    s.box_size = box;
    s.position.resize(n);
    s.velocity.resize(n);
    for (std::uint32_t p = 0; p < n; ++p) {
      s.position[p] = wrap(position_of(p), box);
      s.velocity[p] = motion[cluster_of[p]].velocity;
    }
    return s;
  }

  void sample_until(double t) {
    while (next_sample < t) {
      record_sample(next_sample);
      ++sample_index;
      next_sample = options.first_sample_time *
                    std::pow(10.0, static_cast<double>(sample_index) / options.samples_per_decade);
    }
  }

  StopReason run(bool (Engine::*finished)() const, const char* phase) {
    std::uint64_t validated_at = counters.events;
    while (!(this->*finished)()) {
      if (options.validate_every != 0 && counters.events - validated_at >= options.validate_every) {
        validate_now();
        validated_at = counters.events;
      }
      if (options.between_events && counters.events % kProgressEvery == 0) options.between_events();
      if (queue.empty()) return StopReason::no_more_events;
      if (counters.events >= options.max_events) return StopReason::max_events;
      if (options.interrupt_requested()) {
        return StopReason::interrupted;
      }
      if (queue.top().time > time_threshold) take_time_snapshots(queue.top().time);
      if (queue.top().time > options.max_time) {
        if (rule == CollisionRule::sticking) sample_until(options.max_time);
        now = std::max(now, options.max_time);
        return StopReason::max_time;
      }
      const Event e = queue.pop();
      prefetch_ahead(e);
      ++counters.events;
      if (options.progress && counters.events % kProgressEvery == 0) {
        options.progress({phase, e.time, live, counters.events,
                          rule == CollisionRule::elastic ? counters.elastic_collisions : counters.merges});
      }
      if (stale(e)) {
        ++counters.stale_events;
        if (e.kind == EventKind::contact) for_each_carried_refresh(e, [this](std::uint32_t c) { push_refresh(c); });
        continue;
      }
      if (rule == CollisionRule::sticking) sample_until(e.time);
      same_time = e.time == now ? same_time + 1 : 1;
      now = e.time;
      if (e.kind == EventKind::refresh) {
        ++counters.refreshes;
        anchor(e.cluster_a);
        ++motion[e.cluster_a].version;
        const std::uint32_t changed[1] = {e.cluster_a};
        repredict(changed);
        if (++since_contact % kMotionCheckEvery == 0 && all_velocities_equal()) return StopReason::no_more_events;
        if (since_contact > kStallEventsBase + kStallEventsPerCluster * live) return StopReason::stalled;
        continue;
      }
      since_contact = 0;
      if (rule == CollisionRule::elastic) {
        collide_elastically(e);
        if (same_time > kSameTimeEventsBase + kSameTimeEventsPerCluster * live && !(this->*finished)()) {
          return StopReason::stalled;
        }
      } else {
        merge(e);
        if (live <= cluster_threshold) take_cluster_snapshots();
        if (options.stop_at_cluster_size != 0 && largest_size >= options.stop_at_cluster_size) {
          return StopReason::size_reached;
        }
      }
    }
    if (options.validate_every != 0) validate_now();
    return StopReason::done;
  }

  // Hints only: at N = 10^6 an event's first reads (its clusters' motion, for the version
  // check; their lists of grid cells, for the re-insertion) are DRAM accesses one after
  // another. The next event's are fetched while this one is processed, and this one's grid
  // lists, whose heads were fetched an event ago.
  void prefetch_ahead(const Event& e) const {
    grid.prefetch_list(e.cluster_a);
    if (e.cluster_b != kNull) grid.prefetch_list(e.cluster_b);
    if (queue.empty()) return;
    const Event& next = queue.top();
    __builtin_prefetch(&motion[next.cluster_a]);
    grid.prefetch_head(next.cluster_a);
    if (next.cluster_b != kNull) {
      __builtin_prefetch(&motion[next.cluster_b]);
      grid.prefetch_head(next.cluster_b);
    }
  }

  bool all_velocities_equal() const {
    const Vec2* first = nullptr;
    for (std::uint32_t c = 0; c < n; ++c) {
      if (motion[c].size == 0) continue;
      if (first == nullptr) first = &motion[c].velocity;
      if (motion[c].velocity != *first) return false;
    }
    return true;
  }

  bool thermalized() const { return below_target == 0; }
  bool one_cluster() const { return live <= 1; }

  Vec2 momentum() const {
    Vec2 total = Vec2::Zero();
    for (std::uint32_t c = 0; c < n; ++c) {
      if (motion[c].size != 0) total += static_cast<double>(motion[c].size) * motion[c].velocity;
    }
    return total;
  }

  double kinetic_energy() const {
    double total = 0.0;
    for (std::uint32_t c = 0; c < n; ++c) {
      if (motion[c].size != 0) total += 0.5 * static_cast<double>(motion[c].size) * motion[c].velocity.squaredNorm();
    }
    return total;
  }

  void validate() const;

  // validate(), with the event number, time and number of clusters in the report.
  void validate_now() const {
    try {
      validate();
    } catch (const std::logic_error& e) {
      char where[160];
      std::snprintf(where, sizeof where, "after event %llu at time %.17g with %zu clusters: ",
                    static_cast<unsigned long long>(counters.events), now, live);
      throw std::logic_error(where + std::string(e.what()));
    }
  }

  // After Simulation::release_predictions(): no queue, no grid, no further events.
  void require_predictions(const char* what) const {
    if (predictions_released) throw std::logic_error(std::string(what) + " after release_predictions()");
  }
  // The first prediction, interrupted (see predict_all()): made again before any event.
  // Whether it is whole now.
  bool first_prediction_done() {
    if (first_prediction_pending && !options.interrupt_requested()) predict_all();
    return !first_prediction_pending;
  }
  // The narrow phase's node pairs: counted in the scratches (the serial one holds those of the
  // run before a load).
  std::uint64_t node_pairs_so_far() const {
    std::uint64_t pairs = scratch.node_pairs;
    for (const NarrowPhaseScratch& s : thread_scratch) pairs += s.node_pairs;
    return pairs;
  }

  double box;
  CollisionRule rule;
  SimulationOptions options;
  std::size_t n;
  Sizing sizing;
  bool predictions_released = false;
  // predict_all() was interrupted: the queue is empty (the grid whole, as predict_all()
  // leaves it between waves).
  bool first_prediction_pending = false;

  ClusterForest forest;  // leaf centres are the particles' body offsets
  std::vector<std::uint32_t> cluster_of;
  std::vector<std::uint32_t> next_member;

  std::vector<Motion> motion;
  std::vector<std::uint32_t> first_member;
  std::vector<std::uint32_t> last_member;
  std::size_t live;
  std::uint32_t largest_size = 1;
  std::size_t clusters_at_grid = 0;

  BroadPhase grid;
  EventQueue queue;
  NarrowPhaseScratch scratch;
  std::vector<Box> boxes;
  std::vector<std::uint32_t> stack;
  std::vector<std::uint32_t> candidates;
  std::vector<Event> found_contacts;  // of the cluster being re-predicted, in candidate order
  struct Slot {
    Event event;
    bool found;
    NearUse use;
    NearList built;  // when use.build: the list built for this candidate, kept after the loop
  };
  std::unordered_map<std::uint64_t, NearList> near_lists;
  std::unordered_map<std::uint32_t, std::vector<std::uint32_t>> near_partners;  // clusters with lists
  std::size_t near_entries = 0;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> near_found;
  std::vector<NarrowPhaseScratch::NodePair> near_stack;
  std::vector<std::uint32_t> moved;  // of a merge, up to kNearExtendSize + 1 particles
  std::vector<Slot> slots;
  mutable tbb::enumerable_thread_specific<NarrowPhaseScratch> thread_scratch;
  bool parallel = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism) > 1;
  double parallel_seconds = 0.0;
  double now = 0.0;
  SimulationCounters counters;

  std::vector<std::uint32_t> collisions_of;
  std::size_t below_target;
  std::uint32_t collision_target = 0;

  std::vector<MergeRecord> merges;
  std::uint64_t size_squared_sum = 0;  // over live clusters; sum of sizes is n
  std::vector<TimeSample> series;
  double next_sample = 0.0;
  int sample_index = 0;
  bool stop_sample = false;  // the last sample marks where a phase stopped early
  double kinetic = 0.0;
  static constexpr std::size_t kExactKineticClusters = 64;  // record_sample()

  Vec2 initial_momentum = Vec2::Zero();
  double momentum_scale = 0.0;
  mutable double validated_energy = kNever;
  // The stall checks' counts (run()), kept from one call to the next and saved, so that a
  // resumed run stops where the run without a break does: refreshes since the last
  // collision, and events in a row at the time `now` (not stale ones).
  std::uint64_t since_contact = 0;
  std::uint64_t same_time = 0;

  // Snapshots (SimulationOptions::snapshot_*): run-time options, not part of the saved state.
  std::vector<std::uint32_t> cluster_marks;
  std::vector<double> time_marks;
  std::size_t next_cluster_mark = 0;
  std::size_t next_time_mark = 0;
  std::size_t cluster_threshold = 0;
  double time_threshold = kNever;
};

void Simulation::Engine::validate() const {
  auto fail = [](const std::string& what) { throw std::logic_error("validate: " + what); };
  std::size_t particles = 0, clusters = 0;
  std::vector<std::uint32_t> leaves;
  for (std::uint32_t c = 0; c < n; ++c) {
    if (motion[c].size == 0) continue;
    ++clusters;
    std::size_t members = 0;
    for (std::uint32_t p = first_member[c]; p != kNull; p = next_member[p]) {
      if (cluster_of[p] != c) fail("particle " + std::to_string(p) + " listed in cluster " + std::to_string(c));
      ++members;
    }
    if (members != motion[c].size) fail("cluster " + std::to_string(c) + " size " + std::to_string(motion[c].size) +
                                 " but " + std::to_string(members) + " members");
    particles += members;
    forest.validate(motion[c].root);
    leaves.clear();
    forest.collect_leaves(motion[c].root, leaves);
    if (leaves.size() != members) fail("cluster " + std::to_string(c) + " tree has wrong leaf count");
    for (const std::uint32_t p : leaves) {
      if (cluster_of[p] != c) fail("cluster " + std::to_string(c) + " tree holds particle of another");
    }
    if (!grid.contains(c)) fail("cluster " + std::to_string(c) + " missing from the broad phase");
  }
  if (particles != n || clusters != live) fail("cluster bookkeeping: counts disagree");
  std::uint64_t squares = 0;
  for (std::uint32_t c = 0; c < n; ++c) squares += std::uint64_t{motion[c].size} * motion[c].size;
  if (squares != size_squared_sum) fail("sum of squared cluster sizes is out of date");

  const Vec2 p = momentum();
  if ((p - initial_momentum).norm() > 1e-12 * std::max(1.0, momentum_scale))
    fail("momentum not conserved");
  const double e = kinetic_energy();
  if (rule == CollisionRule::sticking) {
    if (validated_energy != kNever && e > validated_energy * (1 + 1e-12) + 1e-300) fail("kinetic energy rose");
    validated_energy = e;
  }

  ParticleState snapshot;
  snapshot.box_size = box;
  snapshot.position.resize(n);
  for (std::uint32_t i = 0; i < n; ++i) snapshot.position[i] = wrap(position_of(i), box);
  if (const auto overlap = find_overlap(snapshot, &cluster_of)) {
    fail("particles " + std::to_string(overlap->i) + " and " + std::to_string(overlap->j) +
         " of different clusters overlap at distance " + std::to_string(overlap->distance) +
         " (time " + std::to_string(now) + ")");
  }

  // Near lists: between live clusters, listing their own particles, and holding every pair
  // nearer than their invariant allows (from a fresh walk of the two trees).
  std::vector<std::pair<std::uint32_t, std::uint32_t>> near;
  std::vector<NarrowPhaseScratch::NodePair> walk;
  for (const auto& [key, list] : near_lists) {
    const auto lo = static_cast<std::uint32_t>(key >> 32), hi = static_cast<std::uint32_t>(key);
    if (motion[lo].size == 0 || motion[hi].size == 0) fail("a near list of a cluster that merged");
    for (const auto& [p, q] : list.pairs) {
      if (cluster_of[p] != lo || cluster_of[q] != hi) fail("a near list holds a particle of another cluster");
    }
    const Vec2 d = origin_offset(lo, hi);
    const double gap = skin_left(list, d) - 1e-6;
    if (gap <= 0.0) continue;  // used up: rebuilt before its next use
    near.clear();
    near_pairs(forest, motion[lo].root, motion[hi].root, d, gap, box, near, walk);
    std::vector<std::pair<std::uint32_t, std::uint32_t>> listed = list.pairs;
    std::sort(listed.begin(), listed.end());
    for (const auto& pair : near) {
      const Vec2 r = minimum_image(Vec2(position_of(pair.second) - position_of(pair.first)), box);
      if (r.norm() > 1.0 + gap) continue;  // listed by near_pairs' slack only
      if (!std::binary_search(listed.begin(), listed.end(), pair)) {
        fail("near list of clusters " + std::to_string(lo) + " and " + std::to_string(hi) + " misses particles " +
             std::to_string(pair.first) + " and " + std::to_string(pair.second));
      }
    }
  }
}

void require_supported(const SimulationOptions& options) {
  const auto refuse = [](const std::string& what) { throw std::invalid_argument("unsupported simulation options: " + what); };
  if (!(std::isfinite(options.first_sample_time) && options.first_sample_time > 0.0))
    refuse("first_sample_time must be finite and positive");
  if (options.samples_per_decade < 1 || options.samples_per_decade > kMaxSamplesPerDecade)
    refuse("samples_per_decade must be from 1 to " + std::to_string(kMaxSamplesPerDecade));
  if (!(options.near_list_skin >= 0.0 && options.near_list_skin <= kMaxNearListSkin))
    refuse("near_list_skin must be from 0 to " + std::to_string(static_cast<int>(kMaxNearListSkin)) + " diameters");
  for (const double t : options.snapshot_times) {
    if (std::isnan(t)) refuse("a snapshot time is NaN");
  }
}

Simulation::Simulation(ParticleState initial, CollisionRule rule, SimulationOptions options) {
  if (initial.size() == 0) throw std::invalid_argument("a simulation needs at least one particle");
  if (initial.size() >= kNull) throw std::invalid_argument("too many particles");
  require_supported(initial);
  require_supported(options);
  engine_ = std::make_unique<Engine>(initial, rule, std::move(options));
  // Freed before the initial prediction, which is where a dense start's memory peaks: with
  // the state beside it, an N = 10^6, nu = 0.78 run peaked 32 MB higher.
  initial = ParticleState{};
  engine_->predict_all();
}

Simulation::~Simulation() = default;

StopReason Simulation::thermalize(std::uint32_t collisions) {
  Engine& e = *engine_;
  e.require_predictions("thermalize");
  if (e.rule != CollisionRule::elastic) throw std::logic_error("thermalize needs the elastic rule");
  if (!e.first_prediction_done()) return StopReason::interrupted;
  e.collision_target = collisions;
  e.below_target = 0;
  for (const std::uint32_t c : e.collisions_of) e.below_target += c < collisions ? 1 : 0;
  if (e.n < 2) return collisions == 0 ? StopReason::done : StopReason::no_more_events;
  return e.run(&Engine::thermalized, "thermalize");
}

StopReason Simulation::aggregate() {
  Engine& e = *engine_;
  e.require_predictions("aggregate");
  if (e.rule != CollisionRule::sticking) throw std::logic_error("aggregate needs the sticking rule");
  if (!e.first_prediction_done()) return StopReason::interrupted;
  if (e.series.empty()) {
    e.record_sample(e.now);
    e.next_sample = e.now + e.options.first_sample_time;
    e.sample_index = 0;
    e.take_cluster_snapshots();  // the values >= N: the start of aggregation
  } else if (e.stop_sample) {
    e.series.pop_back();  // continuing: the sample of the stop is not on the grid
  }
  e.stop_sample = false;
  const StopReason reason = e.run(&Engine::one_cluster, "aggregate");
  // The loop takes a time value before the first event later than it; one equal to the time
  // of the last merge (or 0 for a single cluster) is taken here.
  if (reason == StopReason::done) e.take_time_snapshots(std::nextafter(e.now, kNever));
  if (e.series.back().time != e.now) {
    e.record_sample(e.now);
    e.stop_sample = reason != StopReason::done;
  }
  return reason;
}

double Simulation::time() const { return engine_->now; }
std::size_t Simulation::particle_count() const { return engine_->n; }
std::size_t Simulation::cluster_count() const { return engine_->live; }

ParticleState Simulation::state() const { return engine_->state_now(); }

std::vector<std::uint32_t> Simulation::cluster_ids() const { return engine_->cluster_of; }
const std::vector<MergeRecord>& Simulation::merges() const { return engine_->merges; }
const std::vector<TimeSample>& Simulation::time_series() const { return engine_->series; }
std::size_t Simulation::snapshots_left() const {
  const Engine& e = *engine_;
  return (e.cluster_marks.size() - e.next_cluster_mark) + (e.time_marks.size() - e.next_time_mark);
}
const SimulationCounters& Simulation::counters() const {
  engine_->counters.node_pairs = engine_->node_pairs_so_far();
  return engine_->counters;
}
std::uint32_t Simulation::largest_cluster() const {
  const Engine& e = *engine_;
  std::uint32_t best = 0;
  for (std::uint32_t c = 1; c < e.n; ++c) {
    if (e.motion[c].size > e.motion[best].size) best = c;
  }
  return best;
}

std::uint32_t Simulation::cluster_size(std::uint32_t cluster) const {
  if (cluster >= engine_->n) throw std::invalid_argument("no such cluster");
  return engine_->motion[cluster].size;
}

void Simulation::repredict_cluster(std::uint32_t cluster) {
  Engine& e = *engine_;
  e.require_predictions("repredict_cluster");
  if (e.first_prediction_pending) throw std::logic_error("repredict_cluster before the first prediction is whole");
  if (cluster >= e.n || e.motion[cluster].size == 0) throw std::invalid_argument("no such cluster");
  e.anchor(cluster);
  ++e.motion[cluster].version;
  const std::uint32_t changed[1] = {cluster};
  e.repredict(changed);
}

double Simulation::parallel_seconds() const { return engine_->parallel_seconds; }
double Simulation::kinetic_energy() const { return engine_->kinetic_energy(); }
Vec2 Simulation::momentum() const { return engine_->momentum(); }
void Simulation::validate() const {
  engine_->require_predictions("validate");
  if (engine_->first_prediction_pending) throw std::logic_error("validate before the first prediction is whole");
  engine_->validate();
}

void Simulation::release_predictions() {
  Engine& e = *engine_;
  e.predictions_released = true;
  e.queue = EventQueue{};
  e.grid.release();
  free_storage(e.slots);
  free_storage(e.found_contacts);
  free_storage(e.candidates);
  free_storage(e.boxes);
  free_storage(e.stack);
  e.drop_all_near_lists();
}

namespace {
// 2: TimeSample gained weight_average_cluster_size. 3: cluster-tree nodes are 40 bytes (no
// padding; a format-2 file read as 3 would be garbage).
// 4: the broad phase's free entries are a list through the entries (a head and a count).
// 5: events carry their clusters' refreshes (Event::refresh_a/b; version_a has 30 bits).
// 6: broad-phase cells list their first clusters inline (BroadPhase::Cell; entries hold
// three values).
// 7: SimulationCounters gained near_lists_built and near_list_pairs.
// 8: the stall checks' counts (Engine::since_contact, same_time) are saved.
// 9: whether the first prediction was interrupted (Engine::first_prediction_pending).
constexpr std::uint32_t kStateFormat = 9;
}

std::string Simulation::save() const {
  ArchiveWriter out;
  save(out);
  return out.bytes();
}

void Simulation::save(ArchiveWriter& out) const {
  engine_->require_predictions("save");
  out.value(kStateFormat);
  engine_->save(out);
}

std::unique_ptr<Simulation> Simulation::load(std::string_view bytes, SimulationOptions options) {
  ArchiveReader in(bytes);
  return load(in, std::move(options));
}

std::unique_ptr<Simulation> Simulation::load(ArchiveReader& in, SimulationOptions options) {
  if (const auto format = in.value<std::uint32_t>(); format != kStateFormat) {
    throw ArchiveError("state format " + std::to_string(format) + ", this build reads format " +
                       std::to_string(kStateFormat) + " (saved by another version of fractal-ed?)");
  }
  const auto n = in.value<std::uint64_t>();
  const auto box = in.value<double>();
  const auto rule = in.value<CollisionRule>();
  if (n == 0 || n >= kNull || !(box > 0.0) || !std::isfinite(box) ||
      (rule != CollisionRule::elastic && rule != CollisionRule::sticking))
    throw ArchiveError("bad header");
  if (n > in.bytes_left()) throw ArchiveError("truncated (fewer bytes than particles)");
  std::unique_ptr<Simulation> sim(new Simulation());
  sim->engine_ = std::make_unique<Engine>(static_cast<std::size_t>(n), box, rule, std::move(options), Engine::Unpredicted{});
  sim->engine_->load(in);
  try {
    require_supported(sim->engine_->options);  // its sampling options come from the bytes
  } catch (const std::invalid_argument& e) {
    throw ArchiveError(e.what());
  }
  return sim;
}

std::string Simulation::state_hash() const {
  // The values of state(), particle by particle: no copy of the state beside the engine.
  const Engine& e = *engine_;
  XXH3_state_t* h = XXH3_createState();
  XXH3_128bits_reset(h);
  const double t = e.now;
  XXH3_128bits_update(h, &t, sizeof t);
  for (std::uint32_t p = 0; p < e.n; ++p) {
    const Vec2 x = wrap(e.position_of(p), e.box);
    const Vec2 v = e.motion[e.cluster_of[p]].velocity;
    const double values[4] = {x.x(), x.y(), v.x(), v.y()};
    XXH3_128bits_update(h, values, sizeof values);
    XXH3_128bits_update(h, &engine_->cluster_of[p], sizeof(std::uint32_t));
  }
  const XXH128_hash_t digest = XXH3_128bits_digest(h);
  XXH3_freeState(h);
  char text[33];
  std::snprintf(text, sizeof text, "%016llx%016llx", static_cast<unsigned long long>(digest.high64),
                static_cast<unsigned long long>(digest.low64));
  return text;
}

}  // namespace fractal
