// Morton keys from 16-bit cell coordinates, interleaved by bit spreading.
#include "fractal/spatial_order.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace fractal {

namespace {

std::uint32_t spread_bits(std::uint32_t v) {  // 16 bits -> even bit positions
  v &= 0xFFFF;
  v = (v | (v << 8)) & 0x00FF00FF;
  v = (v | (v << 4)) & 0x0F0F0F0F;
  v = (v | (v << 2)) & 0x33333333;
  v = (v | (v << 1)) & 0x55555555;
  return v;
}

}  // namespace

std::vector<std::uint32_t> spatial_order(const ParticleState& state) {
  const std::size_t n = state.size();
  const double cells = std::clamp(std::floor(std::sqrt(static_cast<double>(n))), 1.0, 65535.0);
  const double scale = cells / state.box_size;
  std::vector<std::uint32_t> key(n), order(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Vec2 p = wrap(state.position[i], state.box_size);
    const auto cx = static_cast<std::uint32_t>(std::min(cells - 1.0, std::floor(p.x() * scale)));
    const auto cy = static_cast<std::uint32_t>(std::min(cells - 1.0, std::floor(p.y() * scale)));
    key[i] = spread_bits(cx) | (spread_bits(cy) << 1);
  }
  std::iota(order.begin(), order.end(), 0u);
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) { return key[a] < key[b]; });
  return order;
}

ParticleState reordered(const ParticleState& state, const std::vector<std::uint32_t>& order) {
  ParticleState out;
  out.box_size = state.box_size;
  out.position.resize(order.size());
  out.velocity.resize(order.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    out.position[k] = state.position[order[k]];
    out.velocity[k] = state.velocity[order[k]];
  }
  return out;
}

ParticleState restored(const ParticleState& state, const std::vector<std::uint32_t>& order) {
  ParticleState out;
  out.box_size = state.box_size;
  out.position.resize(order.size());
  out.velocity.resize(order.size());
  for (std::size_t k = 0; k < order.size(); ++k) {
    out.position[order[k]] = state.position[k];
    out.velocity[order[k]] = state.velocity[k];
  }
  return out;
}

}  // namespace fractal
