// Orders particles along a Morton (Z-order) curve over cells of about one particle spacing,
// so that particles near in space are near in memory. The elastic phase runs on this order
// (its particle ids are internal); at N = 10^6 it turns most cache misses into hits.
#pragma once

#include <cstdint>
#include <vector>

#include "fractal/particle_state.hpp"

namespace fractal {

// order[k] is the id of the particle placed k-th; a stable sort, so equal cells keep id order.
std::vector<std::uint32_t> spatial_order(const ParticleState& state);

// The state with particle k taken from order[k].
ParticleState reordered(const ParticleState& state, const std::vector<std::uint32_t>& order);

// Inverse of reordered(): particle order[k] takes row k of `state`.
ParticleState restored(const ParticleState& state, const std::vector<std::uint32_t>& order);

}  // namespace fractal
