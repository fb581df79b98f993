// std::floor without its library call in the common case. On baseline x86-64 (no SSE4.1,
// so no roundsd) GCC calls floor() out of line, through an indirect jump, and the gas takes
// a few at every event (a wrapped position, a cell coordinate, a calendar bucket).
#pragma once

#include <cmath>
#include <cstdint>

namespace fractal {

// std::floor(x) in every bit: for x in (0, 2^52) truncation toward zero is the floor (and
// exact in an int64); zero, negative, huge, infinite and NaN inputs go to std::floor.
inline double floor_of(double x) {
  if (x > 0.0 && x < 0x1p52) return static_cast<double>(static_cast<std::int64_t>(x));
  return std::floor(x);
}

}  // namespace fractal
