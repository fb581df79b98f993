#include "fractal/floor.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

namespace fractal {
namespace {

// floor_of must be std::floor in every bit (the gas's cells and calendar buckets, and the
// wrapped positions, may not change by its shortcut).
void expect_same_as_std_floor(double x) {
  const double want = std::floor(x), got = floor_of(x);
  if (std::isnan(want)) {
    EXPECT_TRUE(std::isnan(got)) << x;
    return;
  }
  EXPECT_EQ(std::bit_cast<std::uint64_t>(got), std::bit_cast<std::uint64_t>(want)) << "x = " << x;
}

TEST(FloorOf, EqualsStdFloorAtTheEdgesOfItsShortcut) {
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<double> edges{0.0,
                                  -0.0,
                                  std::numeric_limits<double>::denorm_min(),
                                  -std::numeric_limits<double>::denorm_min(),
                                  std::nextafter(1.0, 0.0),
                                  1.0,
                                  std::nextafter(1.0, 2.0),
                                  -0.5,
                                  -1.0,
                                  std::nextafter(-1.0, 0.0),
                                  0x1p52 - 0.5,
                                  std::nextafter(0x1p52, 0.0),
                                  0x1p52,
                                  0x1p52 + 1.0,
                                  0x1p63,
                                  0x1p70,
                                  -0x1p70,
                                  std::numeric_limits<double>::max(),
                                  inf,
                                  -inf,
                                  std::numeric_limits<double>::quiet_NaN()};
  for (const double x : edges) expect_same_as_std_floor(x);
}

TEST(FloorOf, EqualsStdFloorOverEveryMagnitude) {
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> mantissa(1.0, 2.0);
  std::uniform_int_distribution<int> exponent(-60, 70);
  for (int k = 0; k < 200000; ++k) {
    const double x = std::ldexp(mantissa(rng), exponent(rng));
    expect_same_as_std_floor(x);
    expect_same_as_std_floor(-x);
  }
}

}  // namespace
}  // namespace fractal
