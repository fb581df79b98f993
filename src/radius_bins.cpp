// The table of RadiusBins: for each cell of leading bits from the smallest radius's to the
// largest's, the radii below the cell and those inside it (a cell spans a factor of at most
// 2^(1/256), so it holds a radius boundary only where radii are that close).
#include "fractal/radius_bins.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>

namespace fractal {

RadiusBins::RadiusBins(std::span<const double> squared_radii) : r2_(squared_radii.begin(), squared_radii.end()) {
  if (r2_.empty()) throw std::invalid_argument("RadiusBins: no radii");
  if (!std::is_sorted(r2_.begin(), r2_.end())) throw std::invalid_argument("RadiusBins: radii not ascending");
  // Positive finite doubles order as their bit patterns do; others keep the comparisons.
  if (!(r2_.front() > 0.0) || !std::isfinite(r2_.back())) return;
  first_cell_ = bits(r2_.front()) >> kShift;
  const std::uint64_t last_cell = bits(r2_.back()) >> kShift;
  if (last_cell - first_cell_ >= kMaxCells) return;
  cells_.resize(last_cell - first_cell_ + 1);
  for (std::uint64_t c = first_cell_; c <= last_cell; ++c) {
    const double lo = std::bit_cast<double>(c << kShift);
    const double hi = std::bit_cast<double>((c + 1) << kShift);  // the next cell's smallest value
    const auto from = std::lower_bound(r2_.begin(), r2_.end(), lo);
    const auto to = std::lower_bound(from, r2_.end(), hi);
    cells_[c - first_cell_] = {static_cast<std::uint32_t>(from - r2_.begin()), static_cast<std::uint32_t>(to - from)};
  }
}

}  // namespace fractal
