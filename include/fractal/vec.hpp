// Two-dimensional vectors and the periodic geometry of the square box.
// Invariant: wrap() returns a value in [0, L); minimum_image() a vector in [-L/2, L/2]^2.
#pragma once

#include <Eigen/Core>
#include <cmath>

#include "fractal/floor.hpp"

namespace fractal {

using Vec2 = Eigen::Vector2d;
// The same vector without the 16-byte alignment, for records that would otherwise be padded
// (a cluster-tree node is 48 bytes with the alignment, 40 without). Converts to and from
// Vec2 exactly.
using PackedVec2 = Eigen::Matrix<double, 2, 1, Eigen::DontAlign>;

// Wraps a coordinate into [0, L). The second test guards against x + L rounding to L. A
// coordinate already inside (and not within a few ulps of L, where x / L may round up to 1)
// is returned as the formula gives it, x itself, without waiting for its division (a gas
// collision wraps four coordinates).
inline double wrap(double x, double box_size) {
  if (x > 0.0 && x < box_size * (1.0 - 0x1p-50)) return x;
  double w = x - box_size * floor_of(x / box_size);
  return (w >= box_size || w < 0.0) ? 0.0 : w;
}

inline Vec2 wrap(const Vec2& p, double box_size) {
  return {wrap(p.x(), box_size), wrap(p.y(), box_size)};
}

// Shortest periodic image of a displacement. Within half a box (and not zero, whose sign the
// formula can flip) the formula gives d itself, so d is returned without the rounding, a
// library call on baseline x86-64.
inline double minimum_image(double d, double box_size) {
  if (d != 0.0 && std::abs(d) < 0.5 * box_size) return d;
  return d - box_size * std::nearbyint(d / box_size);
}

inline Vec2 minimum_image(const Vec2& d, double box_size) {
  return {minimum_image(d.x(), box_size), minimum_image(d.y(), box_size)};
}

}  // namespace fractal
