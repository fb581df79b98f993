// A snapshot of the particles in the periodic box: what a run starts from and what the
// outputs record. Positions lie in [0, L); row order is particle id.
#pragma once

#include <cstdint>
#include <vector>

#include "fractal/vec.hpp"

namespace fractal {

struct ParticleState {
  double box_size = 0.0;
  std::vector<Vec2> position;
  std::vector<Vec2> velocity;

  std::size_t size() const { return position.size(); }
};

// One merge of the aggregation, in event order. particle_i belongs to the cluster with the
// lower id, particle_j to the other; cluster_size is the size after the merge.
struct MergeRecord {
  double time = 0.0;
  std::uint32_t particle_i = 0;
  std::uint32_t particle_j = 0;
  std::uint32_t cluster_size = 0;
  // What would be padding, named so that it is always 0: checkpoints save records as raw
  // bytes, and a file should hold no byte that was never written (valgrind flagged them).
  std::uint32_t unused = 0;
};
static_assert(sizeof(MergeRecord) == 24);

inline double packing_fraction(std::size_t particles, double box_size) {
  return static_cast<double>(particles) * 3.14159265358979323846 / (4.0 * box_size * box_size);
}

}  // namespace fractal
