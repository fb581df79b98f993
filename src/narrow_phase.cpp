// Branch and bound over node pairs in order of entry time: a pair whose circles cannot
// overlap before the best contact found so far is pruned. Pairs entering at exactly the
// best time are still opened, so ties are decided by particle ids, not by visit order.
#include "fractal/narrow_phase.hpp"

#include <algorithm>
#include <cmath>

namespace fractal {

namespace {

using NodePair = NarrowPhaseScratch::NodePair;

struct LaterEntry {
  bool operator()(const NodePair& x, const NodePair& y) const { return x.entry > y.entry; }
};

bool earlier(double time, std::uint32_t pa, std::uint32_t pb, const Contact& best) {
  if (time != best.time) return time < best.time;
  return pa != best.particle_a ? pa < best.particle_a : pb < best.particle_b;
}

// Range of image indices k with k*L in [lo, hi].
inline void image_range(double lo, double hi, double box_size, long& first, long& last) {
  first = static_cast<long>(std::ceil(lo / box_size));
  last = static_cast<long>(std::floor(hi / box_size));
}

}  // namespace

Contact first_contact(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b,
                      const Vec2& offset, const Vec2& relative_velocity, double horizon,
                      double box_size, NarrowPhaseScratch& scratch) {
  Contact best;
  best.time = horizon;
  bool found = false;
  const Vec2& u = relative_velocity;
  if (u.x() == 0.0 && u.y() == 0.0) return Contact{};

  const ClusterForest::Node& ra = forest.node(root_a);
  const ClusterForest::Node& rb = forest.node(root_b);
  const double reach = ra.radius + rb.radius;
  // Path of B's root centre relative to A's root centre over the window, in the box of
  // images it can meet.
  const Vec2 start = offset + rb.centre - ra.centre;
  const Vec2 end = start + u * horizon;
  long kx0, kx1, ky0, ky1;
  image_range(-std::max(start.x(), end.x()) - reach, -std::min(start.x(), end.x()) + reach,
              box_size, kx0, kx1);
  image_range(-std::max(start.y(), end.y()) - reach, -std::min(start.y(), end.y()) + reach,
              box_size, ky0, ky1);

  auto& heap = scratch.heap;
  heap.clear();
  for (long kx = kx0; kx <= kx1; ++kx) {
    for (long ky = ky0; ky <= ky1; ++ky) {
      const Vec2 shift = offset + Vec2(static_cast<double>(kx) * box_size,
                                       static_cast<double>(ky) * box_size);
      const double entry = overlap_entry_time(shift + rb.centre - ra.centre, u, reach);
      if (entry <= horizon) heap.push_back({entry, root_a, root_b, shift});
    }
  }
  std::make_heap(heap.begin(), heap.end(), LaterEntry{});

  while (!heap.empty()) {
    std::pop_heap(heap.begin(), heap.end(), LaterEntry{});
    const NodePair pair = heap.back();
    heap.pop_back();
    if (pair.entry > best.time) break;
    ++scratch.node_pairs;
    const bool leaf_a = forest.is_leaf(pair.a);
    const bool leaf_b = forest.is_leaf(pair.b);
    if (leaf_a && leaf_b) {
      const Vec2 r = pair.shift + forest.node(pair.b).centre - forest.node(pair.a).centre;
      const double t = contact_time(r, u);
      if (t <= best.time && (!found || earlier(t, pair.a, pair.b, best))) {
        best = {t, pair.a, pair.b};
        found = true;
      }
      continue;
    }
    // Open the larger circle (or the one that is not a leaf).
    const ClusterForest::Node& na = forest.node(pair.a);
    const ClusterForest::Node& nb = forest.node(pair.b);
    const bool open_a = !leaf_a && (leaf_b || na.radius >= nb.radius);
    const std::uint32_t children[2] = {open_a ? na.child1 : nb.child1,
                                       open_a ? na.child2 : nb.child2};
    for (const std::uint32_t child : children) {
      const std::uint32_t a = open_a ? child : pair.a;
      const std::uint32_t b = open_a ? pair.b : child;
      const ClusterForest::Node& ca = forest.node(a);
      const ClusterForest::Node& cb = forest.node(b);
      const double entry =
          overlap_entry_time(pair.shift + cb.centre - ca.centre, u, ca.radius + cb.radius);
      if (entry <= best.time) {
        heap.push_back({entry, a, b, pair.shift});
        std::push_heap(heap.begin(), heap.end(), LaterEntry{});
      }
    }
  }
  return found ? best : Contact{};
}

}  // namespace fractal
