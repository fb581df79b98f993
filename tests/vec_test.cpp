// The periodic geometry: minimum_image() returns a displacement within half a box without
// rounding, and the rounding formula's value everywhere, bit for bit (signs of zero included).
#include "fractal/vec.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

namespace fractal {
namespace {

double by_rounding(double d, double box) { return d - box * std::nearbyint(d / box); }

TEST(MinimumImage, IsTheRoundingFormulaBitForBit) {
  for (const double box : {1.0, 3.0, 10034.543947307326, 31731.0}) {
    std::vector<double> d = {0.0, -0.0, 0.5 * box, -0.5 * box, std::nextafter(0.5 * box, 0.0),
                             std::nextafter(-0.5 * box, 0.0), box, -box, 1.5 * box, -2.5 * box, 1e-300, -1e-300,
                             std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN()};
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<double> u(-3.0 * box, 3.0 * box);
    for (int k = 0; k < 100000; ++k) d.push_back(u(rng));
    for (const double x : d) {
      const double want = by_rounding(x, box), got = minimum_image(x, box);
      if (std::isnan(want)) {
        EXPECT_TRUE(std::isnan(got)) << x;
      } else {
        EXPECT_EQ(std::bit_cast<std::uint64_t>(got), std::bit_cast<std::uint64_t>(want)) << "d = " << x << ", L = " << box;
      }
    }
  }
}

TEST(MinimumImage, LiesWithinHalfABox) {
  const double box = 7.0;
  for (double x = -30.0; x <= 30.0; x += 0.37) EXPECT_LE(std::abs(minimum_image(x, box)), 0.5 * box) << x;
}

// wrap()'s formula, without the shortcut for coordinates already inside the box.
double by_floor(double x, double box) {
  const double w = x - box * std::floor(x / box);
  return (w >= box || w < 0.0) ? 0.0 : w;
}

TEST(Wrap, IsTheFloorFormulaBitForBit) {
  for (const double box : {1.0, 3.0, 10034.543947307326, 31731.0}) {
    std::vector<double> x = {0.0, -0.0, box, -box, std::nextafter(box, 0.0), std::nextafter(box, 2.0 * box),
                             box * (1.0 - 0x1p-50), std::nextafter(box * (1.0 - 0x1p-50), 0.0),
                             std::nextafter(box * (1.0 - 0x1p-50), box), std::numeric_limits<double>::denorm_min(),
                             -std::numeric_limits<double>::denorm_min(), 1e-300, 2.5 * box, -2.5 * box};
    // The ulps just below L, where x / L rounds up to 1 and the formula gives 0.
    for (double v = box, k = 0; k < 64; ++k) x.push_back(v = std::nextafter(v, 0.0));
    std::mt19937_64 rng(5);
    std::uniform_real_distribution<double> u(-3.0 * box, 3.0 * box);
    for (int k = 0; k < 100000; ++k) x.push_back(u(rng));
    for (const double v : x) {
      EXPECT_EQ(std::bit_cast<std::uint64_t>(wrap(v, box)), std::bit_cast<std::uint64_t>(by_floor(v, box)))
          << "x = " << v << ", L = " << box;
    }
  }
}

}  // namespace
}  // namespace fractal
