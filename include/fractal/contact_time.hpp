// Contact times of unit-diameter disks and of bounding circles moving with constant
// relative velocity. The forms avoid cancellation (DESIGN.md §4): t = c / (-b + sqrt(b² - ac)),
// with the discriminant written as b² - ac = a R² - (r × u)² (Lagrange's identity), whose
// round-off scales with |u|² instead of |r|²|u|²: grazing contacts at a distance stay accurate.
#pragma once

#include <limits>

#include "fractal/vec.hpp"

namespace fractal {

inline constexpr double kNever = std::numeric_limits<double>::infinity();

// First time tau >= 0 at which two disks of diameter 1, at relative position r (j minus i)
// with relative velocity u (v_j minus v_i), touch: |r + u tau| = 1 while approaching.
// Touching or overlapping (by round-off) and approaching gives 0; receding, missing or
// equal velocities give kNever.
inline double contact_time(const Vec2& r, const Vec2& u) {
  const double b = r.dot(u);
  if (b >= 0.0) return kNever;
  const double c = r.dot(r) - 1.0;
  if (c <= 0.0) return 0.0;
  const double cross = r.x() * u.y() - r.y() * u.x();
  const double discriminant = u.dot(u) - cross * cross;
  if (discriminant < 0.0) return kNever;
  return c / (-b + std::sqrt(discriminant));
}

// First time tau >= 0 at which two circles whose radii sum to radius_sum overlap:
// |r + u tau| <= radius_sum. Already overlapping gives 0 (they may still separate);
// a bound for every contact of the disks the circles enclose.
inline double overlap_entry_time(const Vec2& r, const Vec2& u, double radius_sum) {
  const double c = r.dot(r) - radius_sum * radius_sum;
  if (c <= 0.0) return 0.0;
  const double b = r.dot(u);
  if (b >= 0.0) return kNever;
  const double cross = r.x() * u.y() - r.y() * u.x();
  const double discriminant = u.dot(u) * (radius_sum * radius_sum) - cross * cross;
  if (discriminant < 0.0) return kNever;
  return c / (-b + std::sqrt(discriminant));
}

}  // namespace fractal
