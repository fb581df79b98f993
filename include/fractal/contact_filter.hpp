// Which of two pairs of unit-diameter disks can touch at all, both at once and without a
// data-dependent branch: contact_time()'s two kNever exits (receding; a path that misses)
// computed with the same operations in the same order, so that a pair left out is exactly
// one for which contact_time() gives kNever. A gas prediction tests its candidates in pairs
// with it and calls contact_time() only for those that pass (in a dilute gas, the few that
// approach on paths that come within a diameter), instead of taking a mispredicted branch for
// about every other candidate.
#pragma once

#include <cstdint>

namespace fractal {

// Two lanes of doubles (GCC's vector extensions: SSE2 on x86-64, plain code elsewhere), and
// a comparison's lanes (all ones or zero).
using Lanes2 = double __attribute__((vector_size(16)));
using Mask2 = std::int64_t __attribute__((vector_size(16)));

// Bit k is set unless contact_time({rx[k], ry[k]}, {ux[k], uy[k]}) is sure to be kNever:
// for inputs that are not NaN, the bit is set exactly when contact_time() returns a time.
// (A NaN lane's bit is set: the scalar test then decides.)
inline unsigned may_contact(Lanes2 rx, Lanes2 ry, Lanes2 ux, Lanes2 uy) {
  const Lanes2 b = rx * ux + ry * uy;
  const Lanes2 c = (rx * rx + ry * ry) - 1.0;
  const Lanes2 cross = rx * uy - ry * ux;
  const Lanes2 discriminant = (ux * ux + uy * uy) - cross * cross;
  const Mask2 never = (b >= 0.0) | ((c > 0.0) & (discriminant < 0.0));
  return static_cast<unsigned>((never[0] == 0 ? 1u : 0u) | (never[1] == 0 ? 2u : 0u));
}

}  // namespace fractal
