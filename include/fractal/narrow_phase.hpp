// First contact between two clusters within a prediction window, by branch and bound over
// pairs of bounding-circle tree nodes, for every periodic image of the second cluster that
// the relative path can reach. Invariant: the result is the earliest contact in
// [0, horizon] under the order (time, particle of A, particle of B), whatever the visit order.
#pragma once

#include <tbb/enumerable_thread_specific.h>

#include <cstdint>
#include <utility>
#include <vector>

#include "fractal/cluster_tree.hpp"
#include "fractal/contact_time.hpp"

namespace fractal {

struct Contact {
  double time = kNever;  // relative to the start of the window
  std::uint32_t particle_a = 0;
  std::uint32_t particle_b = 0;
  bool found() const { return time != kNever; }
};

// The order of contacts: time, then particle of A, then particle of B.
inline bool earlier(const Contact& c, const Contact& best) {
  if (c.time != best.time) return c.time < best.time;
  return c.particle_a != best.particle_a ? c.particle_a < best.particle_a : c.particle_b < best.particle_b;
}

// Reusable working memory; one per thread.
struct NarrowPhaseScratch {
  struct NodePair {
    double entry;
    std::uint32_t a;
    std::uint32_t b;
    Vec2 shift;  // B's body origin relative to A's, this image
  };
  std::vector<NodePair> heap;
  std::uint64_t node_pairs = 0;  // visited, for the counters
};

// Tree root_a belongs to cluster A, root_b to cluster B. `offset` is B's body origin minus
// A's body origin at the window start, `relative_velocity` is V_B - V_A, `horizon` the window
// length and `box_size` the period.
Contact first_contact(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b,
                      const Vec2& offset, const Vec2& relative_velocity, double horizon,
                      double box_size, NarrowPhaseScratch& scratch);

// The same contact, with the search split into independent subtrees (a breadth-first
// frontier of about kSplitFrontier node pairs) that run as tasks; each subtree reports its
// own earliest contact and the reduction takes the minimum in frontier order. For pairs of
// large clusters, where one pair can take milliseconds. The subtrees share their pruning
// bound, so the contact found never depends on timing, but the work done (the node-pair
// counter) can vary from run to run when several threads take part.
inline constexpr std::size_t kSplitFrontier = 64;
Contact first_contact_split(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b,
                            const Vec2& offset, const Vec2& relative_velocity, double horizon, double box_size,
                            tbb::enumerable_thread_specific<NarrowPhaseScratch>& scratches);

// Every pair of particles, one of A and one of B, whose disks are at most `gap` apart (centre
// distance at most 1 + gap) in their nearest image, appended to `out` as (particle of A,
// particle of B); pairs a little farther apart (by round-off) may be listed too, none nearer
// is left out. `offset` is B's body origin minus A's. A tree walk pruned by the circles'
// distance; `stack` is working memory.
void near_pairs(const ClusterForest& forest, std::uint32_t root_a, std::uint32_t root_b, const Vec2& offset,
                double gap, double box_size, std::vector<std::pair<std::uint32_t, std::uint32_t>>& out,
                std::vector<NarrowPhaseScratch::NodePair>& stack);

}  // namespace fractal
