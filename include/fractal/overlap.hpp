// O(N) search for overlapping disks with a periodic cell grid of side >= 1; used to check
// inputs and, in validation, that particles of different clusters never overlap.
#pragma once

#include <cstdint>
#include <optional>
#include <vector>

#include "fractal/particle_state.hpp"

namespace fractal {

struct Overlap {
  std::uint32_t i;
  std::uint32_t j;
  double distance;
};

// The overlapping pair (centre distance < 1 - tolerance) with the smallest (i, j), if any.
// With `cluster_of`, pairs in the same cluster are ignored.
std::optional<Overlap> find_overlap(const ParticleState& state,
                                    const std::vector<std::uint32_t>* cluster_of = nullptr,
                                    double tolerance = 1e-9);

}  // namespace fractal
