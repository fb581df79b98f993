// Branch and bound over node pairs in order of entry time: a pair whose circles cannot
// overlap before the best contact found so far is pruned. Pairs entering at exactly the
// best time are still opened, so ties are decided by particle ids, not by visit order.
#include "fractal/narrow_phase.hpp"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <stdexcept>

namespace fractal {

namespace {

using NodePair = NarrowPhaseScratch::NodePair;
// Far more than any run reaches (a window bounds the path, and clusters span a few boxes at
// most: tens of images a pair), far fewer than would hang a search (a damaged node's centre
// at 10^6 boxes asked for 10^9).
constexpr double kMaxImagesPerAxis = 1 << 20;
constexpr double kMaxImages = 1 << 20;

struct LaterEntry {
  bool operator()(const NodePair& x, const NodePair& y) const { return x.entry > y.entry; }
};

// Range of image indices k with k*L in [lo, hi]. A range that is not finite, or absurdly
// long, comes only from a path the engine does not support (its window is bounded by what a
// cluster travels in it; require_supported() refuses the speeds that break that): an error,
// not a loop over 2^63 images (a speed of 1e-300 spun here forever).
inline void image_range(double lo, double hi, double box_size, long& first, long& last) {
  const double f = std::ceil(lo / box_size), l = std::floor(hi / box_size);
  if (!(std::isfinite(f) && std::isfinite(l) && l - f < kMaxImagesPerAxis))
    throw std::logic_error("narrow phase: a relative path that reaches no countable set of periodic images");
  first = static_cast<long>(f);
  last = static_cast<long>(l);
}

// The root pairs, one per periodic image of B that the relative path can reach.
void root_pairs(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b, const Vec2& offset,
                const Vec2& u, double horizon, double box_size, std::vector<NodePair>& out) {
  const ClusterForest::Node& ra = forest.node(root_a);
  const ClusterForest::Node& rb = forest.node(root_b);
  const double reach = ra.radius + rb.radius;
  const Vec2 start = offset + rb.centre - ra.centre;
  const Vec2 end = start + u * horizon;
  long kx0, kx1, ky0, ky1;
  image_range(-std::max(start.x(), end.x()) - reach, -std::min(start.x(), end.x()) + reach, box_size, kx0, kx1);
  image_range(-std::max(start.y(), end.y()) - reach, -std::min(start.y(), end.y()) + reach, box_size, ky0, ky1);
  // (Both ranges within kMaxImagesPerAxis, their product fits a double exactly.)
  if (static_cast<double>(kx1 - kx0 + 1) * static_cast<double>(ky1 - ky0 + 1) > kMaxImages)
    throw std::logic_error("narrow phase: a relative path that reaches more periodic images than any run can");
  for (long kx = kx0; kx <= kx1; ++kx) {
    for (long ky = ky0; ky <= ky1; ++ky) {
      const Vec2 shift = offset + Vec2(static_cast<double>(kx) * box_size, static_cast<double>(ky) * box_size);
      const double entry = overlap_entry_time(shift + rb.centre - ra.centre, u, reach);
      if (entry <= horizon) out.push_back({entry, root_a, root_b, shift});
    }
  }
}

// Which node of a pair a search opens: the larger circle, never a leaf (a, if not a leaf,
// when both are equal).
inline bool opens_a(bool leaf_a, bool leaf_b, const ClusterForest::Node& na, const ClusterForest::Node& nb) {
  return !leaf_a && (leaf_b || na.radius >= nb.radius);
}

// Appends the child pairs of `pair` (opening the larger circle) that can overlap by `limit`.
// The children of what a kept pair will open are fetched as it is kept: a pair waits in the
// search's heap for a while, and the tree's nodes (40 bytes a particle) are far out of cache
// in a large scene, where that read was half of this function's time.
void open_pair(const ClusterForest& forest, const NodePair& pair, const Vec2& u, double limit,
               std::vector<NodePair>& out) {
  const bool leaf_a = forest.is_leaf(pair.a);
  const bool leaf_b = forest.is_leaf(pair.b);
  const ClusterForest::Node& na = forest.node(pair.a);
  const ClusterForest::Node& nb = forest.node(pair.b);
  const bool open_a = opens_a(leaf_a, leaf_b, na, nb);
  const std::uint32_t children[2] = {open_a ? na.child1 : nb.child1, open_a ? na.child2 : nb.child2};
  for (const std::uint32_t child : children) {
    const std::uint32_t a = open_a ? child : pair.a;
    const std::uint32_t b = open_a ? pair.b : child;
    const ClusterForest::Node& ca = forest.node(a);
    const ClusterForest::Node& cb = forest.node(b);
    const double entry = overlap_entry_time(pair.shift + cb.centre - ca.centre, u, ca.radius + cb.radius);
    if (entry > limit) continue;
    out.push_back({entry, a, b, pair.shift});
    const bool leaf_ca = forest.is_leaf(a), leaf_cb = forest.is_leaf(b);
    if (!(leaf_ca && leaf_cb)) {
      const ClusterForest::Node& next = opens_a(leaf_ca, leaf_cb, ca, cb) ? ca : cb;
      forest.prefetch(next.child1);
      forest.prefetch(next.child2);
    }
  }
}

// Lowers a shared bound to t (never raises it).
void lower(std::atomic<double>& bound, double t) {
  double current = bound.load(std::memory_order_relaxed);
  while (t < current && !bound.compare_exchange_weak(current, t, std::memory_order_relaxed)) {
  }
}

// Branch and bound from the pairs already in scratch.heap. With `shared`, searches of other
// subtrees lower the pruning bound too; a pair holding the earliest contact enters no later
// than that contact, so it is never pruned, and the result does not depend on timing.
Contact search(const ClusterForest& forest, const Vec2& u, double horizon, NarrowPhaseScratch& scratch,
               std::atomic<double>* shared = nullptr) {
  Contact best;
  best.time = horizon;
  bool found = false;
  auto& heap = scratch.heap;
  std::make_heap(heap.begin(), heap.end(), LaterEntry{});
  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), LaterEntry{});
    const NodePair pair = heap.back();
    heap.pop_back();
    const double bound = shared ? std::min(best.time, shared->load(std::memory_order_relaxed)) : best.time;
    if (pair.entry > bound) break;
    ++scratch.node_pairs;
    if (forest.is_leaf(pair.a) && forest.is_leaf(pair.b)) {
      const Vec2 r = pair.shift + forest.node(pair.b).centre - forest.node(pair.a).centre;
      const Contact c{contact_time(r, u), pair.a, pair.b};
      if (c.time <= best.time && (!found || earlier(c, best))) {
        best = c;
        found = true;
        if (shared) lower(*shared, c.time);
      }
      continue;
    }
    const std::size_t before = heap.size();
    open_pair(forest, pair, u, bound, heap);
    for (std::size_t i = before; i < heap.size(); ++i) std::push_heap(heap.begin(), heap.begin() + i + 1, LaterEntry{});
  }
  return found ? best : Contact{};
}

// Below this many diameters of slack, distances are taken as equal (round-off of
// coordinates up to 1e4 is about 1e-12).
constexpr double kNearSlack = 1e-9;

}  // namespace

void near_pairs(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b, const Vec2& offset,
                double gap, double box_size, std::vector<std::pair<std::uint32_t, std::uint32_t>>& out,
                std::vector<NodePair>& stack) {
  const ClusterForest::Node& ra = forest.node(root_a);
  const ClusterForest::Node& rb = forest.node(root_b);
  const double reach = ra.radius + rb.radius + gap + kNearSlack;
  const Vec2 start = offset + rb.centre - ra.centre;
  long kx0, kx1, ky0, ky1;
  image_range(-start.x() - reach, -start.x() + reach, box_size, kx0, kx1);
  image_range(-start.y() - reach, -start.y() + reach, box_size, ky0, ky1);
  stack.clear();
  for (long kx = kx0; kx <= kx1; ++kx) {
    for (long ky = ky0; ky <= ky1; ++ky) {
      stack.push_back({0.0, root_a, root_b,
                       Vec2(offset + Vec2(static_cast<double>(kx) * box_size, static_cast<double>(ky) * box_size))});
    }
  }
  const double leaf_reach = 1.0 + gap + kNearSlack;
  // Depth first, through a short queue in front of the stack: a pair's nodes are fetched as
  // it enters the queue and read kLookahead pairs later, so that about that many node reads
  // are in flight at once instead of one (the trees of large clusters are far out of cache;
  // their reads were most of this walk's time). The pairs found do not depend on the order.
  constexpr std::size_t kLookahead = 16;
  NodePair ahead[kLookahead];
  std::size_t head = 0, queued = 0;
  for (;;) {
    while (queued < kLookahead && !stack.empty()) {
      const NodePair& next = stack.back();
      forest.prefetch(next.a);
      forest.prefetch(next.b);
      ahead[(head + queued++) % kLookahead] = next;
      stack.pop_back();
    }
    if (queued == 0) break;
    const NodePair pair = ahead[head];
    head = (head + 1) % kLookahead;
    --queued;
    const ClusterForest::Node& na = forest.node(pair.a);
    const ClusterForest::Node& nb = forest.node(pair.b);
    const Vec2 r = pair.shift + nb.centre - na.centre;
    const bool leaf_a = forest.is_leaf(pair.a), leaf_b = forest.is_leaf(pair.b);
    if (leaf_a && leaf_b) {
      if (r.squaredNorm() <= leaf_reach * leaf_reach) out.emplace_back(pair.a, pair.b);
      continue;
    }
    const double within = na.radius + nb.radius + gap + kNearSlack;
    if (r.squaredNorm() > within * within) continue;
    const bool open_a = opens_a(leaf_a, leaf_b, na, nb);
    const ClusterForest::Node& opened = open_a ? na : nb;
    for (const std::uint32_t child : {opened.child1, opened.child2}) {
      stack.push_back({0.0, open_a ? child : pair.a, open_a ? pair.b : child, pair.shift});
    }
  }
}

Contact first_contact(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b,
                      const Vec2& offset, const Vec2& relative_velocity, double horizon,
                      double box_size, NarrowPhaseScratch& scratch) {
  const Vec2& u = relative_velocity;
  if (u.x() == 0.0 && u.y() == 0.0) return Contact{};
  scratch.heap.clear();
  root_pairs(forest, root_a, root_b, offset, u, horizon, box_size, scratch.heap);
  return search(forest, u, horizon, scratch);
}

Contact first_contact_split(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b,
                            const Vec2& offset, const Vec2& relative_velocity, double horizon, double box_size,
                            tbb::enumerable_thread_specific<NarrowPhaseScratch>& scratches) {
  const Vec2& u = relative_velocity;
  if (u.x() == 0.0 && u.y() == 0.0) return Contact{};
  // Frontier: open pairs breadth-first, a whole level at a time, until there are enough
  // independent subtrees to share out. It depends on the trees only, never on threads.
  std::vector<NodePair> frontier, next;
  root_pairs(forest, root_a, root_b, offset, u, horizon, box_size, frontier);
  while (frontier.size() < kSplitFrontier) {
    next.clear();
    bool opened = false;
    for (const NodePair& p : frontier) {
      if (forest.is_leaf(p.a) && forest.is_leaf(p.b)) {
        next.push_back(p);
      } else {
        open_pair(forest, p, u, horizon, next);
        opened = true;
      }
    }
    frontier.swap(next);
    if (!opened) break;
  }
  std::vector<Contact> results(frontier.size());
  std::atomic<double> bound{horizon};
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, frontier.size(), 1), [&](const tbb::blocked_range<std::size_t>& r) {
    NarrowPhaseScratch& scratch = scratches.local();
    for (std::size_t i = r.begin(); i != r.end(); ++i) {
      scratch.heap.assign(1, frontier[i]);
      results[i] = search(forest, u, horizon, scratch, &bound);
    }
  });
  Contact best;
  for (const Contact& c : results) {  // fixed order; the total order decides
    if (c.found() && (!best.found() || earlier(c, best))) best = c;
  }
  return best;
}

}  // namespace fractal
