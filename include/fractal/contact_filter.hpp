// Which of two pairs of unit-diameter disks can touch at all, both at once and without a
// data-dependent branch: contact_time()'s two kNever exits (receding; a path that misses)
// computed with the same operations in the same order, so that a pair left out is exactly
// one for which contact_time() gives kNever. A gas prediction tests its candidates in pairs
// with it and calls contact_time() only for those that pass (in a dilute gas, the few that
// approach on paths that come within a diameter), instead of taking a mispredicted branch for
// about every other candidate.
#pragma once

#include <cstdint>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define FRACTAL_FOUR_LANES 1
#endif

namespace fractal {

// Two lanes of doubles (GCC's vector extensions: SSE2 on x86-64, plain code elsewhere), and
// a comparison's lanes (all ones or zero), made, combined and read as bits through these
// helpers. On x86-64 they are SSE2 intrinsics: GCC 12 rebuilt the lanes of an '&' or '|' of
// two vector comparisons one by one (a dozen instructions) before the mask could be read.
using Lanes2 = double __attribute__((vector_size(16)));
#if defined(__SSE2__)
using Mask2 = __m128d;
inline Mask2 lanes_less_equal(Lanes2 a, Lanes2 b) { return _mm_cmple_pd(a, b); }
inline Mask2 lanes_less(Lanes2 a, Lanes2 b) { return _mm_cmplt_pd(a, b); }
inline Mask2 both(Mask2 a, Mask2 b) { return _mm_and_pd(a, b); }
inline Mask2 either(Mask2 a, Mask2 b) { return _mm_or_pd(a, b); }
// Bit k set where lane k of m is all ones.
inline unsigned lane_bits(Mask2 m) { return static_cast<unsigned>(_mm_movemask_pd(m)); }
#else
using Mask2 = std::int64_t __attribute__((vector_size(16)));
inline Mask2 lanes_less_equal(Lanes2 a, Lanes2 b) { return a <= b; }
inline Mask2 lanes_less(Lanes2 a, Lanes2 b) { return a < b; }
inline Mask2 both(Mask2 a, Mask2 b) { return a & b; }
inline Mask2 either(Mask2 a, Mask2 b) { return a | b; }
inline unsigned lane_bits(Mask2 m) { return (m[0] != 0 ? 1u : 0u) | (m[1] != 0 ? 2u : 0u); }
#endif

// All ones in lane k when contact_time({rx[k], ry[k]}, {ux[k], uy[k]}) is sure to be kNever
// (for inputs that are not NaN exactly when it is; a NaN lane is zero: the scalar test then
// decides).
inline Mask2 never_contact(Lanes2 rx, Lanes2 ry, Lanes2 ux, Lanes2 uy) {
  const Lanes2 b = rx * ux + ry * uy;
  const Lanes2 c = (rx * rx + ry * ry) - 1.0;
  const Lanes2 cross = rx * uy - ry * ux;
  const Lanes2 discriminant = (ux * ux + uy * uy) - cross * cross;
  const Lanes2 zero{0.0, 0.0};
  return either(lanes_less_equal(zero, b), both(lanes_less(zero, c), lanes_less(discriminant, zero)));
}

// Bit k is set unless contact_time({rx[k], ry[k]}, {ux[k], uy[k]}) is sure to be kNever:
// for inputs that are not NaN, the bit is set exactly when contact_time() returns a time.
// (A NaN lane's bit is set: the scalar test then decides.)
inline unsigned may_contact(Lanes2 rx, Lanes2 ry, Lanes2 ux, Lanes2 uy) {
  return ~lane_bits(never_contact(rx, ry, ux, uy)) & 3u;
}

#if defined(FRACTAL_FOUR_LANES)
// The same test on four lanes at once, in AVX's 256-bit registers, for code built for AVX
// with [[gnu::target("avx")]] and run only where four_lanes_available() (the default build is
// baseline x86-64; AVX has no FMA, and the project builds with -ffp-contract=off, so every
// lane rounds as contact_time() does). The helpers that take or give a Lanes4 are always
// inlined, so that a caller not built for AVX (whose vector ABI differs) cannot compile.
using Lanes4 = double __attribute__((vector_size(32)));
[[gnu::target("avx"), gnu::always_inline]] inline __m256d never_contact4(Lanes4 rx, Lanes4 ry, Lanes4 ux, Lanes4 uy) {
  const Lanes4 b = rx * ux + ry * uy;
  const Lanes4 c = (rx * rx + ry * ry) - 1.0;
  const Lanes4 cross = rx * uy - ry * ux;
  const Lanes4 discriminant = (ux * ux + uy * uy) - cross * cross;
  const __m256d zero = _mm256_setzero_pd();
  return _mm256_or_pd(_mm256_cmp_pd(zero, __m256d(b), _CMP_LE_OS),
                      _mm256_and_pd(_mm256_cmp_pd(zero, __m256d(c), _CMP_LT_OS),
                                    _mm256_cmp_pd(__m256d(discriminant), zero, _CMP_LT_OS)));
}
// Four doubles from memory (any alignment), and one double in every lane.
[[gnu::target("avx"), gnu::always_inline]] inline Lanes4 lanes4_from(const double* p) { return Lanes4(_mm256_loadu_pd(p)); }
[[gnu::target("avx"), gnu::always_inline]] inline Lanes4 lanes4_of(double v) { return Lanes4(_mm256_set1_pd(v)); }
// Two doubles from low (lanes 0-1) and two from high (lanes 2-3).
[[gnu::target("avx"), gnu::always_inline]] inline Lanes4 lanes4_from(const double* low, const double* high) {
  return Lanes4(_mm256_loadu2_m128d(high, low));
}
// may_contact() on four lanes: bits 0..3.
[[gnu::target("avx"), gnu::always_inline]] inline unsigned may_contact4(Lanes4 rx, Lanes4 ry, Lanes4 ux, Lanes4 uy) {
  return ~static_cast<unsigned>(_mm256_movemask_pd(never_contact4(rx, ry, ux, uy))) & 15u;
}
// may_contact4() of four pairs given as arrays of four, for callers not built for AVX (a
// function without the target cannot pass or take a Lanes4: its ABI differs).
[[gnu::target("avx")]] inline unsigned may_contact4(const double* rx, const double* ry, const double* ux, const double* uy) {
  return may_contact4(lanes4_from(rx), lanes4_from(ry), lanes4_from(ux), lanes4_from(uy));
}
// Whether this CPU (and its operating system) runs AVX code.
inline bool four_lanes_available() { return __builtin_cpu_supports("avx"); }

// The same test on eight lanes, in AVX-512's registers, for code built with
// [[gnu::target("avx512f")]] and run only where eight_lanes_available(): bit k of the mask is
// set where lane k is sure to be kNever (the same operations in the same order, no FMA).
using Lanes8 = double __attribute__((vector_size(64)));
[[gnu::target("avx512f"), gnu::always_inline]] inline __mmask8 never_contact8(Lanes8 rx, Lanes8 ry, Lanes8 ux, Lanes8 uy) {
  const Lanes8 b = rx * ux + ry * uy;
  const Lanes8 c = (rx * rx + ry * ry) - 1.0;
  const Lanes8 cross = rx * uy - ry * ux;
  const Lanes8 discriminant = (ux * ux + uy * uy) - cross * cross;
  const __m512d zero = _mm512_setzero_pd();
  return static_cast<__mmask8>(_mm512_cmp_pd_mask(zero, __m512d(b), _CMP_LE_OS) |
                               (_mm512_cmp_pd_mask(zero, __m512d(c), _CMP_LT_OS) &
                                _mm512_cmp_pd_mask(__m512d(discriminant), zero, _CMP_LT_OS)));
}
// Lanes 0-3 from low and 4-7 from high; four doubles from memory at low and four at high.
[[gnu::target("avx512f"), gnu::always_inline]] inline Lanes8 lanes8_join(Lanes4 low, Lanes4 high) {
  return __builtin_shufflevector(low, high, 0, 1, 2, 3, 4, 5, 6, 7);
}
[[gnu::target("avx512f"), gnu::always_inline]] inline Lanes8 lanes8_from(const double* low, const double* high) {
  return lanes8_join(Lanes4(_mm256_loadu_pd(low)), Lanes4(_mm256_loadu_pd(high)));
}
[[gnu::target("avx512f"), gnu::always_inline]] inline Lanes8 lanes8_of(double v) { return Lanes8(_mm512_set1_pd(v)); }
// Lanes where a >= b, and where a <= b (false for NaN), as bits.
[[gnu::target("avx512f"), gnu::always_inline]] inline __mmask8 lanes8_at_least(Lanes8 a, double b) {
  return _mm512_cmp_pd_mask(__m512d(a), _mm512_set1_pd(b), _CMP_GE_OQ);
}
[[gnu::target("avx512f"), gnu::always_inline]] inline __mmask8 lanes8_at_most(Lanes8 a, double b) {
  return _mm512_cmp_pd_mask(__m512d(a), _mm512_set1_pd(b), _CMP_LE_OQ);
}
// may_contact() on eight lanes (bits 0..7), of pairs given as arrays of eight, for callers not
// built for AVX-512.
[[gnu::target("avx512f")]] inline unsigned may_contact8(const double* rx, const double* ry, const double* ux, const double* uy) {
  return ~static_cast<unsigned>(never_contact8(Lanes8(_mm512_loadu_pd(rx)), Lanes8(_mm512_loadu_pd(ry)),
                                              Lanes8(_mm512_loadu_pd(ux)), Lanes8(_mm512_loadu_pd(uy)))) &
         0xffu;
}
// Whether this CPU (and its operating system) runs AVX-512 code.
inline bool eight_lanes_available() { return __builtin_cpu_supports("avx512f"); }
#else
// Builds without the four- and eight-lane filters (not x86-64): never.
inline bool four_lanes_available() { return false; }
inline bool eight_lanes_available() { return false; }
#endif

}  // namespace fractal
