// How many radii of an ascending list lie below a distance, by a table of the distances'
// leading bits instead of a comparison with each radius: the counting of the fractal
// dimension asks this for every particle and every centre (6 * 10^8 times for the
// observables of an N = 10^7 run).
#pragma once

#include <bit>
#include <cstdint>
#include <span>
#include <vector>

namespace fractal {

class RadiusBins {
 public:
  // squared_radii: ascending. below() is exact for any of them; the table is built only
  // for positive, finite ones spanning at most kMaxCells cells (else each call compares).
  explicit RadiusBins(std::span<const double> squared_radii);

  // The number of squared radii r2 with r2 < d2: what a comparison with each gives.
  std::size_t below(double d2) const {
    if (!(d2 > r2_.front())) return 0;  // also NaN, as no comparison holds for it
    if (d2 > r2_.back()) return r2_.size();
    if (cells_.empty()) return compared(0, r2_.size(), d2);
    // Here r2_.front() < d2 <= r2_.back(): its cell is in the table.
    const Cell& c = cells_[(bits(d2) >> kShift) - first_cell_];
    return c.inside == 0 ? c.base : compared(c.base, c.base + c.inside, d2);
  }

 private:
  // A cell: the doubles that share their leading 20 bits (sign, exponent, 8 bits of the
  // mantissa), 1/256 of a binade. base: radii below its smallest value; inside: radii in it.
  static constexpr int kShift = 44;
  static constexpr std::size_t kMaxCells = std::size_t{1} << 16;  // 256 binades, 512 KB
  struct Cell {
    std::uint32_t base;
    std::uint32_t inside;
  };
  static std::uint64_t bits(double x) { return std::bit_cast<std::uint64_t>(x); }
  // from, plus the radii of [from, to) below d2.
  std::size_t compared(std::size_t from, std::size_t to, double d2) const {
    std::size_t count = from;
    for (std::size_t j = from; j < to; ++j) count += r2_[j] < d2 ? 1 : 0;
    return count;
  }

  std::vector<double> r2_;
  std::uint64_t first_cell_ = 0;
  std::vector<Cell> cells_;
};

}  // namespace fractal
