// RadiusBins against the comparison it replaces, over radii as the fractal dimension lays
// them out (log-spaced, a few or very many), equal and extreme radii, and distances on,
// next to and between the radii.
#include "fractal/radius_bins.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

namespace fractal {
namespace {

std::size_t compared(const std::vector<double>& r2, double d2) {
  std::size_t count = 0;
  for (const double r : r2) count += r < d2 ? 1 : 0;
  return count;
}

// Squared radii log-spaced from r_min to r_max, as fractal_dimension makes them.
std::vector<double> log_spaced(double r_min, double r_max, std::size_t count) {
  std::vector<double> r2(count);
  const double step = (std::log(r_max) - std::log(r_min)) / static_cast<double>(count - 1);
  for (std::size_t j = 0; j < count; ++j) {
    const double r = j + 1 == count ? r_max : std::exp(std::log(r_min) + step * static_cast<double>(j));
    r2[j] = r * r;
  }
  return r2;
}

// Every squared radius, its neighbouring doubles, random values over and beyond the range,
// and the special values: below() must agree with the comparison on each.
void expect_same_as_comparing(const std::vector<double>& r2) {
  const RadiusBins bins(r2);
  std::vector<double> d2 = {0.0, -0.0, std::numeric_limits<double>::denorm_min(), std::numeric_limits<double>::min(),
                            std::numeric_limits<double>::infinity(), std::numeric_limits<double>::quiet_NaN(),
                            std::numeric_limits<double>::max()};
  for (const double r : r2) {
    d2.push_back(r);
    d2.push_back(std::nextafter(r, 0.0));
    d2.push_back(std::nextafter(r, std::numeric_limits<double>::infinity()));
  }
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int k = 0; k < 20000; ++k) d2.push_back(r2.back() * 2.0 * u(rng));
  for (int k = 0; k < 20000; ++k) d2.push_back(r2.front() * std::exp(u(rng) * std::log(r2.back() / r2.front() + 2.0)));
  for (const double x : d2) ASSERT_EQ(bins.below(x), compared(r2, x)) << "d2 = " << x;
}

TEST(RadiusBins, AgreeWithComparingOnTheDefaultRadii) {
  expect_same_as_comparing(log_spaced(2.0, 300.0, 20));
  expect_same_as_comparing(log_spaced(2.0, 15000.0, 20));  // an N = 10^7 cluster's range
}

TEST(RadiusBins, AgreeWithComparingWhereSeveralRadiiShareACell) {
  // 5000 radii from 2 to 3: about 8 a cell of 1/256 of a binade (in d^2).
  expect_same_as_comparing(log_spaced(2.0, 3.0, 5000));
  expect_same_as_comparing(log_spaced(2.0, 300.0, 2));
}

TEST(RadiusBins, AgreeWithComparingForEqualAndSingleRadii) {
  expect_same_as_comparing({4.0, 4.0, 4.0, 9.0, 9.0});
  expect_same_as_comparing({1.0});
  expect_same_as_comparing({4.0, std::nextafter(4.0, 5.0), 16.0});
}

TEST(RadiusBins, AgreeWithComparingWithoutATable) {
  // Radii from zero, spanning more binades than the table holds, or infinite: each call
  // compares.
  expect_same_as_comparing({0.0, 1.0, 4.0});
  expect_same_as_comparing({1e-100, 1.0, 1e100});
  expect_same_as_comparing({1.0, 4.0, std::numeric_limits<double>::infinity()});
}

TEST(RadiusBins, RefusesNoRadiiAndRadiiOutOfOrder) {
  EXPECT_THROW(RadiusBins(std::vector<double>{}), std::invalid_argument);
  EXPECT_THROW(RadiusBins(std::vector<double>{4.0, 1.0}), std::invalid_argument);
}

}  // namespace
}  // namespace fractal
