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

// The velocity components the engine supports: 0, or a magnitude from 1e-100 to 1e100 (NaN
// and infinities never). Above, a speed's square overflows; below, it underflows, and a path
// that moves has no finite contact time and no countable periodic images (a speed component
// of 1e-300 hung the narrow phase).
inline constexpr double kMaxSpeedComponent = 1e100;
inline constexpr double kMinSpeedComponent = 1e-100;
inline bool supported_speed_component(double v) {
  const double a = v < 0.0 ? -v : v;
  return v == 0.0 || (a >= kMinSpeedComponent && a <= kMaxSpeedComponent);
}

// Throws std::invalid_argument for a state the engine cannot run: a box size that is not
// finite and positive (or below 1, a disk's diameter, with two or more particles: a disk
// would overlap its own image), a position that is not finite, or a velocity component that
// supported_speed_component() refuses (the message names the first such particle).
// Simulation and ElasticGas check what they are built from with it.
void require_supported(const ParticleState& state);

inline double packing_fraction(std::size_t particles, double box_size) {
  return static_cast<double>(particles) * 3.14159265358979323846 / (4.0 * box_size * box_size);
}

}  // namespace fractal
