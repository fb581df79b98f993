#include "fractal/index_sort.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstdint>
#include <random>
#include <vector>

namespace fractal {
namespace {

// sort_indices must give std::sort's order for every length, on either side of the
// network's sizes (16, 32, 64 keys) and beyond them (std::sort), with keys anywhere below
// UINT32_MAX, repeated or not.
TEST(SortIndices, EqualsStdSortAtEveryLength) {
  std::mt19937_64 random(7);
  for (std::size_t n = 0; n <= 80; ++n) {
    for (int round = 0; round < 50; ++round) {
      std::vector<std::uint32_t> keys(n);
      const std::uint32_t top = round % 3 == 0 ? 8u : UINT32_MAX - 1;  // repeats, or the whole range
      std::uniform_int_distribution<std::uint32_t> key(0, top);
      for (auto& k : keys) k = key(random);
      std::vector<std::uint32_t> want = keys;
      std::sort(want.begin(), want.end());
      sort_indices(keys.data(), keys.size());
      ASSERT_EQ(keys, want) << "n = " << n << ", round " << round;
    }
  }
}

TEST(SortIndices, LeavesTheKeysAroundTheListAlone) {
  // The network loads and stores whole registers under a mask: nothing past the list changes.
  for (std::size_t n = 0; n <= 70; ++n) {
    std::vector<std::uint32_t> keys(n + 40, 12345u);
    for (std::size_t i = 0; i < n; ++i) keys[20 + i] = static_cast<std::uint32_t>((n - i) * 7);
    sort_indices(keys.data() + 20, n);
    for (std::size_t i = 0; i < 20; ++i) ASSERT_EQ(keys[i], 12345u) << n;
    for (std::size_t i = 20 + n; i < keys.size(); ++i) ASSERT_EQ(keys[i], 12345u) << n;
    ASSERT_TRUE(std::is_sorted(keys.begin() + 20, keys.begin() + 20 + static_cast<std::ptrdiff_t>(n))) << n;
  }
}

}  // namespace
}  // namespace fractal
