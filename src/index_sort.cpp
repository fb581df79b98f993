#include "fractal/index_sort.hpp"

#include <algorithm>
#include <array>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define FRACTAL_INDEX_NETWORK 1
#endif

namespace fractal {

#if defined(FRACTAL_INDEX_NETWORK)
namespace {

// The bitonic network on 64 keys, key i in lane i % 16 of register i / 16. Stage (k, j)
// compares key i with key i ^ j; in a block of k keys that sorts ascending (i & k == 0) the
// lower of the two keeps the smaller, in one that sorts descending the larger. For j < 16
// the partner lies in the same register (a permutation of its lanes), for j >= 16 in another
// one. The network on the first 16 or 32 keys is its first stages (k up to 16 or 32: every
// key then has i & k == 0 in the last block, which ascends).
constexpr std::uint32_t kKeys = 64, kLanes = 16, kRegisters = kKeys / kLanes;

struct Stage {
  std::uint32_t k, j;
  std::array<std::uint32_t, kLanes> partner;           // lane i's partner lane (j < 16)
  std::array<std::uint16_t, kRegisters> takes_larger;  // per register, its lanes that keep the larger key
};

constexpr Stage stage_of(std::uint32_t k, std::uint32_t j) {
  Stage s{k, j, {}, {}};
  for (std::uint32_t lane = 0; lane < kLanes; ++lane) s.partner[lane] = (lane ^ j) % kLanes;
  for (std::uint32_t r = 0; r < kRegisters; ++r) {
    for (std::uint32_t lane = 0; lane < kLanes; ++lane) {
      const std::uint32_t i = r * kLanes + lane;
      const bool ascending = (i & k) == 0, lower = (i & j) == 0;
      if (lower != ascending) s.takes_larger[r] = static_cast<std::uint16_t>(s.takes_larger[r] | (1u << lane));
    }
  }
  return s;
}

// The stages in order: k = 2, 4, ..., 64, and for each k, j = k / 2, ..., 1.
constexpr std::size_t kStages = 21;  // 1 + 2 + ... + 6
constexpr std::array<Stage, kStages> make_network() {
  std::array<Stage, kStages> stages{};
  std::size_t s = 0;
  for (std::uint32_t k = 2; k <= kKeys; k *= 2) {
    for (std::uint32_t j = k / 2; j >= 1; j /= 2) stages[s++] = stage_of(k, j);
  }
  return stages;
}
constexpr std::array<Stage, kStages> kNetwork = make_network();

// (Every lane, through the zero-masking forms: GCC 12's plain ones take an undefined source
// that -Wmaybe-uninitialized reports.)
constexpr __mmask16 kAll = 0xffff;

// The network's stages for the keys of the first kRegs registers (1, 2 or 4).
template <std::uint32_t kRegs>
[[gnu::target("avx512f"), gnu::always_inline]] inline void network(__m512i (&v)[kRegs]) {
#pragma GCC unroll 21
  for (const Stage& st : kNetwork) {
    if (st.k > kRegs * kLanes) break;
    if (st.j < kLanes) {
      const __m512i partner = _mm512_loadu_si512(st.partner.data());
      for (std::uint32_t r = 0; r < kRegs; ++r) {
        const __m512i other = _mm512_maskz_permutexvar_epi32(kAll, partner, v[r]);
        const __m512i low = _mm512_maskz_min_epu32(kAll, v[r], other), high = _mm512_maskz_max_epu32(kAll, v[r], other);
        v[r] = _mm512_mask_mov_epi32(low, static_cast<__mmask16>(st.takes_larger[r]), high);
      }
      continue;
    }
    const std::uint32_t apart = st.j / kLanes;  // registers between partners
    for (std::uint32_t r = 0; r < kRegs; ++r) {
      const std::uint32_t q = r | apart;
      if (q == r || q >= kRegs) continue;
      const __m512i low = _mm512_maskz_min_epu32(kAll, v[r], v[q]), high = _mm512_maskz_max_epu32(kAll, v[r], v[q]);
      const bool ascending = ((r * kLanes) & st.k) == 0;
      v[r] = ascending ? low : high;
      v[q] = ascending ? high : low;
    }
  }
}

// The n <= 16 * kRegs keys at first, padded with UINT32_MAX (which sorts last), through the
// network and back.
template <std::uint32_t kRegs>
[[gnu::target("avx512f"), gnu::noinline]] void sort_in_registers(std::uint32_t* first, std::size_t n) {
  __m512i v[kRegs];
  __mmask16 used[kRegs];
  for (std::uint32_t r = 0; r < kRegs; ++r) {
    const std::size_t from = r * kLanes, have = n > from ? std::min<std::size_t>(n - from, kLanes) : 0;
    used[r] = static_cast<__mmask16>((1u << have) - 1u);
    v[r] = _mm512_mask_loadu_epi32(_mm512_set1_epi32(-1), used[r], first + from);
  }
  network<kRegs>(v);
  for (std::uint32_t r = 0; r < kRegs; ++r) _mm512_mask_storeu_epi32(first + r * kLanes, used[r], v[r]);
}

bool network_available() {
  static const bool available = __builtin_cpu_supports("avx512f");
  return available;
}

}  // namespace
#endif

void sort_indices(std::uint32_t* first, std::size_t n) {
  if (n <= 1) return;
#if defined(FRACTAL_INDEX_NETWORK)
  if (n <= kKeys && network_available()) {
    if (n <= 16) return sort_in_registers<1>(first, n);
    if (n <= 32) return sort_in_registers<2>(first, n);
    return sort_in_registers<4>(first, n);
  }
#endif
  std::sort(first, first + n);
}

}  // namespace fractal
