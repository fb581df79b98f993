// Observables from a run's outputs (analysis.hpp). Sums run in index order and the parallel
// parts (the counting, one task a centre; sorts of distinct keys) give the same result on
// any number of threads: the inputs alone decide every bit of the result. The costly parts
// are the unwrap (a sorted grid of unit cells, O(M log M)) and the counting (K·M distance
// evaluations, each a look-up in RadiusBins), about 8 s at M = 10^7.
#include "fractal/analysis.hpp"
#include "fractal/radius_bins.hpp"
#include "fractal/release_pages.hpp"

#include <tbb/parallel_for.h>
#include <tbb/parallel_sort.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <random>
#include <sstream>
#include <stdexcept>
#include <type_traits>

namespace fractal {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ---------------------------------------------------------------------------------------
// A grid of cells no smaller than the contact distance, kept sparse so that memory is O(M)
// whatever the box size: particles sorted by cell, and an open-addressing hash table from
// each occupied cell to its run of particles (lookups only, so the result does not depend
// on the hash). A row's cells hash to consecutive slots (the row is hashed, the column
// added), so that the three cells of a row around a particle are one or two cache lines,
// not three random ones. Where the periodic grid has at most kDenseCellsPerParticle cells a
// particle (a dense scene), each cell's run is found by its index instead: same runs, same
// visits, without a hash probe into a table of twice the particles for each of them.
constexpr std::size_t kDenseCellsPerParticle = 4;

class ContactGrid {
 public:
  ContactGrid(std::span<const Vec2> positions, double box_size) : box_(box_size) {
    if (box_ > 0.0) {
      cells_per_side_ = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::floor(box_ / kContactDistance)));
      width_ = box_ / static_cast<double>(cells_per_side_);
    } else {
      width_ = kContactDistance;
    }
    const auto cells = static_cast<std::size_t>(cells_per_side_) * static_cast<std::size_t>(cells_per_side_);
    if (box_ > 0.0 && cells <= kDenseCellsPerParticle * positions.size()) {
      // Counting sort by cell index (stable: increasing particle index within a cell).
      run_start_.assign(cells + 1, 0);
      std::vector<std::uint32_t> cell(positions.size());
      for (std::size_t i = 0; i < positions.size(); ++i) {
        const auto [ix, iy] = cell_of(positions[i]);
        cell[i] = static_cast<std::uint32_t>(ix * cells_per_side_ + iy);
        ++run_start_[cell[i] + 1];
      }
      for (std::size_t c = 1; c <= cells; ++c) run_start_[c] += run_start_[c - 1];
      particles_.resize(positions.size());
      std::vector<std::uint32_t> fill(run_start_.begin(), run_start_.end() - 1);
      for (std::size_t i = 0; i < positions.size(); ++i) particles_[fill[cell[i]]++] = static_cast<std::uint32_t>(i);
      return;
    }
    std::vector<std::pair<std::uint64_t, std::uint32_t>> entries(positions.size());
    for (std::size_t i = 0; i < positions.size(); ++i) {
      const auto [ix, iy] = cell_of(positions[i]);
      entries[i] = {key(ix, iy), static_cast<std::uint32_t>(i)};
    }
    tbb::parallel_sort(entries.begin(), entries.end());  // distinct (index): one order on any threads
    particles_.resize(entries.size());
    for (std::size_t i = 0; i < entries.size(); ++i) particles_[i] = entries[i].second;
    std::size_t occupied = 0;  // cells, each a run of entries
    for (std::size_t i = 0; i < entries.size(); ++i) occupied += i == 0 || entries[i].first != entries[i - 1].first;
    std::size_t capacity = 16;
    while (capacity < 2 * occupied) capacity *= 2;
    mask_ = capacity - 1;
    slots_.assign(capacity, Slot{});
    for (std::size_t b = 0; b < entries.size();) {
      std::size_t e = b + 1;
      while (e < entries.size() && entries[e].first == entries[b].first) ++e;
      std::size_t h = hash(entries[b].first) & mask_;
      while (slots_[h].end != 0) h = (h + 1) & mask_;
      slots_[h] = {entries[b].first, static_cast<std::uint32_t>(b), static_cast<std::uint32_t>(e)};
      b = e;
    }
  }

  std::pair<std::int64_t, std::int64_t> cell_of(const Vec2& p) const {
    auto index = [&](double x) {
      auto i = static_cast<std::int64_t>(std::floor(x / width_));
      if (box_ > 0.0) i = std::clamp<std::int64_t>(i, 0, cells_per_side_ - 1);
      return i;
    };
    return {index(p.x()), index(p.y())};
  }

  // The particles sorted by cell (then by index): rank k is particle(k).
  std::uint32_t particle(std::size_t rank) const { return particles_[rank]; }

  // Calls visit(k) for the rank k of every particle in the 3x3 cells around p's cell (each
  // cell once), cell by cell, each cell's in increasing rank (and so increasing index).
  template <class Visit>
  void for_each_near(const Vec2& p, Visit&& visit) const {
    const auto [cx, cy] = cell_of(p);
    std::array<std::uint64_t, 9> cells{};
    std::size_t count = 0;
    for (std::int64_t dx = -1; dx <= 1; ++dx) {
      for (std::int64_t dy = -1; dy <= 1; ++dy) {
        std::int64_t x = cx + dx, y = cy + dy;
        if (box_ > 0.0) {
          x = (x % cells_per_side_ + cells_per_side_) % cells_per_side_;
          y = (y % cells_per_side_ + cells_per_side_) % cells_per_side_;
        }
        const std::uint64_t k = run_start_.empty() ? key(x, y) : static_cast<std::uint64_t>(x * cells_per_side_ + y);
        // Fewer than three cells per side: neighbour cells repeat; visit each once.
        if (std::find(cells.begin(), cells.begin() + static_cast<std::ptrdiff_t>(count), k) ==
            cells.begin() + static_cast<std::ptrdiff_t>(count)) {
          cells[count++] = k;
        }
      }
    }
    if (!run_start_.empty()) {
      for (std::size_t c = 0; c < count; ++c) {
        const std::size_t index = static_cast<std::size_t>(cells[c]);
        for (std::uint32_t k = run_start_[index]; k < run_start_[index + 1]; ++k) visit(k);
      }
      return;
    }
    for (std::size_t c = 0; c < count; ++c) {
      for (std::size_t h = hash(cells[c]) & mask_; slots_[h].end != 0; h = (h + 1) & mask_) {
        if (slots_[h].key != cells[c]) continue;
        for (std::uint32_t k = slots_[h].begin; k < slots_[h].end; ++k) visit(k);
        break;
      }
    }
  }

 private:
  struct Slot {
    std::uint64_t key = 0;
    std::uint32_t begin = 0;
    std::uint32_t end = 0;  // 0: empty slot (an occupied cell has end > begin >= 0)
  };

  // Cell coordinates in 32 bits each (offset so that negative plane cells fit).
  static std::uint64_t key(std::int64_t ix, std::int64_t iy) {
    return (static_cast<std::uint64_t>(ix + 0x80000000LL) << 32) | (static_cast<std::uint64_t>(iy + 0x80000000LL) & 0xffffffffu);
  }
  // The row (the high half: ix) through the splitmix64 finaliser, plus the column.
  static std::uint64_t hash(std::uint64_t k) {
    std::uint64_t row = k >> 32;
    row ^= row >> 30;
    row *= 0xbf58476d1ce4e5b9ULL;
    row ^= row >> 27;
    row *= 0x94d049bb133111ebULL;
    return (row ^ (row >> 31)) + (k & 0xffffffffu);
  }

  double box_;
  std::int64_t cells_per_side_ = 0;
  double width_ = 1.0;
  std::vector<std::uint32_t> particles_;  // sorted by cell, then index
  std::vector<std::uint32_t> run_start_;  // dense grid: cell c's run is [run_start_[c], run_start_[c + 1])
  std::vector<Slot> slots_;
  std::size_t mask_ = 0;
};

Vec2 displacement(const Vec2& from, const Vec2& to, double box_size) {
  const Vec2 d = to - from;
  return box_size > 0.0 ? minimum_image(d, box_size) : d;
}

Vec2 mean_position(std::span<const Vec2> positions) {
  Vec2 sum{0.0, 0.0};
  for (const Vec2& p : positions) sum += p;
  return positions.empty() ? sum : Vec2(sum / static_cast<double>(positions.size()));
}

double gyration_radius(std::span<const Vec2> positions, const Vec2& centre) {
  if (positions.empty()) return 0.0;
  double sum = 0.0;
  for (const Vec2& p : positions) sum += (p - centre).squaredNorm();
  return std::sqrt(sum / static_cast<double>(positions.size()));
}

// High 64 bits of the 128-bit product a b, in portable C++.
std::uint64_t multiply_high(std::uint64_t a, std::uint64_t b) {
  const std::uint64_t a_lo = a & 0xffffffffu, a_hi = a >> 32, b_lo = b & 0xffffffffu, b_hi = b >> 32;
  const std::uint64_t lo_lo = a_lo * b_lo, lo_hi = a_lo * b_hi, hi_lo = a_hi * b_lo, hi_hi = a_hi * b_hi;
  const std::uint64_t middle = (lo_lo >> 32) + (lo_hi & 0xffffffffu) + (hi_lo & 0xffffffffu);
  return hi_hi + (lo_hi >> 32) + (hi_lo >> 32) + (middle >> 32);
}

// K distinct indices in [0, n) from the stream; all of them (in order) when K >= n.
// index = floor(u n / 2^64): defined by the 64-bit draws alone, unlike the standard
// distributions, whose algorithms are implementation-defined.
std::vector<std::uint32_t> draw_distinct(std::mt19937_64& rng, std::size_t n, std::size_t k) {
  std::vector<std::uint32_t> chosen;
  if (k >= n) {
    chosen.resize(n);
    std::iota(chosen.begin(), chosen.end(), 0u);
    return chosen;
  }
  chosen.reserve(k);
  while (chosen.size() < k) {
    const auto index = static_cast<std::uint32_t>(multiply_high(rng(), n));
    if (std::find(chosen.begin(), chosen.end(), index) == chosen.end()) chosen.push_back(index);
  }
  return chosen;
}

double sample_std(std::span<const double> values) {
  if (values.size() < 2) return kNaN;
  double mean = 0.0;
  for (double v : values) mean += v;
  mean /= static_cast<double>(values.size());
  double sum = 0.0;
  for (double v : values) sum += (v - mean) * (v - mean);
  return std::sqrt(sum / static_cast<double>(values.size() - 1));
}

CountingResult count_and_fit(std::span<const Vec2> positions, std::vector<std::uint32_t> centres,
                             std::span<const double> radius, double box_size, std::size_t drop_largest) {
  CountingResult r;
  r.centres = std::move(centres);
  r.counts = count_within_radii(positions, r.centres, radius, box_size);
  const std::size_t n_r = radius.size();
  const std::size_t k = r.counts.size();
  r.mean_count.assign(n_r, 0.0);
  r.std_count.assign(n_r, 0.0);
  std::vector<double> column(k);
  for (std::size_t j = 0; j < n_r; ++j) {
    double sum = 0.0;
    for (std::size_t c = 0; c < k; ++c) {
      column[c] = static_cast<double>(r.counts[c][j]);
      sum += column[c];
    }
    r.mean_count[j] = k > 0 ? sum / static_cast<double>(k) : kNaN;
    r.std_count[j] = k > 1 ? sample_std(column) : 0.0;
  }
  const std::size_t last = n_r > drop_largest ? n_r - drop_largest : 0;
  r.fit = fit_power_law(radius, r.mean_count, 0, last);
  r.dimension = r.fit.exponent;
  std::vector<double> y(n_r);
  for (std::size_t c = 0; c < k; ++c) {
    for (std::size_t j = 0; j < n_r; ++j) y[j] = static_cast<double>(r.counts[c][j]);
    r.centre_dimensions.push_back(fit_power_law(radius, y, 0, last).exponent);
  }
  r.error = k > 1 ? sample_std(r.centre_dimensions) / std::sqrt(static_cast<double>(k)) : kNaN;
  return r;
}

}  // namespace

// ---------------------------------------------------------------------------------------

PowerLawFit fit_power_law(std::span<const double> x, std::span<const double> y, std::size_t first,
                          std::size_t last) {
  if (x.size() != y.size()) throw std::invalid_argument("fit_power_law: x and y differ in length");
  PowerLawFit fit;
  fit.first = std::min(first, x.size());
  fit.last = std::clamp(last, fit.first, x.size());
  fit.exponent = fit.prefactor = fit.exponent_error = fit.x_min = fit.x_max = kNaN;
  std::vector<double> lx, ly;
  for (std::size_t i = fit.first; i < fit.last; ++i) {
    if (x[i] > 0.0 && y[i] > 0.0 && std::isfinite(x[i]) && std::isfinite(y[i])) {
      lx.push_back(std::log(x[i]));
      ly.push_back(std::log(y[i]));
      fit.x_min = lx.size() == 1 ? x[i] : std::min(fit.x_min, x[i]);
      fit.x_max = lx.size() == 1 ? x[i] : std::max(fit.x_max, x[i]);
    }
  }
  fit.points = lx.size();
  if (fit.points < 2) {
    fit.points = 0;
    return fit;
  }
  const double n = static_cast<double>(fit.points);
  double mx = 0.0, my = 0.0;
  for (std::size_t i = 0; i < lx.size(); ++i) {
    mx += lx[i];
    my += ly[i];
  }
  mx /= n;
  my /= n;
  double sxx = 0.0, sxy = 0.0;
  for (std::size_t i = 0; i < lx.size(); ++i) {
    sxx += (lx[i] - mx) * (lx[i] - mx);
    sxy += (lx[i] - mx) * (ly[i] - my);
  }
  if (!(sxx > 0.0)) {  // all x equal: no slope
    fit.points = 0;
    return fit;
  }
  const double slope = sxy / sxx;
  const double intercept = my - slope * mx;
  fit.exponent = slope;
  fit.prefactor = std::exp(intercept);
  if (fit.points >= 3) {
    double ssr = 0.0;
    for (std::size_t i = 0; i < lx.size(); ++i) {
      const double e = ly[i] - (intercept + slope * lx[i]);
      ssr += e * e;
    }
    fit.exponent_error = std::sqrt(ssr / (n - 2.0) / sxx);
  }
  return fit;
}

// ---------------------------------------------------------------------------------------

UnwrappedCluster unwrap_cluster(std::span<const Vec2> wrapped, double box_size) {
  UnwrappedCluster out;
  const std::size_t m = wrapped.size();
  if (m == 0) return out;
  std::vector<Vec2> local(wrapped.begin(), wrapped.end());
  if (box_size > 0.0) {
    for (Vec2& p : local) p = wrap(p, box_size);
  }
  const ContactGrid grid(local, box_size);
  // The walk runs over ranks (the particles in cell order), so that the neighbours it reads
  // lie together in memory instead of anywhere in the cluster. It visits the same particles
  // in the same order as by index, and lifts each the same way: the result is the same bit
  // for bit. (With the rows' cells in consecutive slots, `analyze` of an N = 10^7 run went
  // from 15.9-17.1 to 13.5-13.9 s; bench/RESULTS.md.)
  std::vector<Vec2> at(m);       // wrapped position by rank
  std::vector<Vec2> lifted(m);   // unwrapped position by rank
  std::vector<std::uint32_t> rank_of(m);
  for (std::size_t k = 0; k < m; ++k) {
    const std::uint32_t i = grid.particle(k);
    at[k] = local[i];
    rank_of[i] = static_cast<std::uint32_t>(k);
  }
  free_storage(local);
  constexpr double contact2 = kContactDistance * kContactDistance;
  std::vector<std::uint8_t> visited(m, 0);
  std::vector<std::uint32_t> queue;
  queue.reserve(m);
  for (std::size_t seed = 0; seed < m; ++seed) {
    const std::uint32_t s = rank_of[seed];
    if (visited[s]) continue;
    ++out.components;
    lifted[s] = seed == 0 ? wrapped[0] : Vec2(wrapped[0] + displacement(at[rank_of[0]], at[s], box_size));
    visited[s] = 1;
    queue.clear();
    queue.push_back(s);
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::uint32_t i = queue[head];
      grid.for_each_near(at[i], [&](std::uint32_t j) {
        if (j == i) return;
        const Vec2 d = displacement(at[i], at[j], box_size);
        if (d.squaredNorm() > contact2) return;
        const Vec2 p = lifted[i] + d;
        if (!visited[j]) {
          visited[j] = 1;
          lifted[j] = p;
          queue.push_back(j);
        } else if ((p - lifted[j]).squaredNorm() > 0.25) {
          // Reached again through a path that went around the torus.
          out.wraps_around = true;
        }
      });
    }
  }
  free_storage(at);
  out.position.resize(m);
  for (std::size_t k = 0; k < m; ++k) out.position[grid.particle(k)] = lifted[k];
  return out;
}

// ---------------------------------------------------------------------------------------

std::vector<std::vector<std::uint32_t>> count_within_radii(std::span<const Vec2> positions,
                                                           std::span<const std::uint32_t> centres,
                                                           std::span<const double> radius, double box_size) {
  std::vector<double> r2(radius.size());
  for (std::size_t j = 0; j < radius.size(); ++j) r2[j] = radius[j] * radius[j];
  if (!std::is_sorted(r2.begin(), r2.end())) throw std::invalid_argument("count_within_radii: radii not ascending");
  std::vector<std::vector<std::uint32_t>> counts(centres.size());
  if (r2.empty()) return counts;
  // The first radius with d <= r (the particle counts for it and every larger one) is the
  // number of radii below d, from a table of d^2's leading bits: one look-up and, rarely, a
  // comparison, instead of a comparison with each radius (a branchless count, which had
  // replaced a binary search that mispredicted; bench/RESULTS.md).
  const RadiusBins bins(r2);
  // One task a centre, each writing its own row: the same counts on any number of threads.
  // A loop for each metric, with its own copy of the table's bounds: the minimum image's
  // library call would otherwise make it reload them for every particle.
  const auto count = [&](auto periodic) {
    tbb::parallel_for(std::size_t{0}, centres.size(), [&](std::size_t c) {
      const RadiusBins own = bins;
      std::vector<std::uint32_t> histogram(radius.size() + 1, 0u);
      const Vec2 centre = positions[centres[c]];
      for (const Vec2& p : positions) {
        const Vec2 d = p - centre;
        histogram[own.below((periodic ? minimum_image(d, box_size) : d).squaredNorm())]++;
      }
      auto& row = counts[c];
      row.resize(radius.size());
      std::uint32_t cumulative = 0;
      for (std::size_t j = 0; j < radius.size(); ++j) {
        cumulative += histogram[j];
        row[j] = cumulative;
      }
    });
  };
  if (box_size > 0.0) {
    count(std::true_type{});
  } else {
    count(std::false_type{});
  }
  return counts;
}

namespace {
// What both fractal_dimension overloads refuse (the one that unwraps, before it unwraps).
void check_fractal_dimension_arguments(std::span<const Vec2> wrapped, const FractalDimensionOptions& options) {
  if (wrapped.empty()) throw std::invalid_argument("fractal_dimension: empty cluster");
  if (options.radii < 2) throw std::invalid_argument("fractal_dimension: need at least two radii");
}
}  // namespace

FractalDimensionResult fractal_dimension(std::span<const Vec2> wrapped, double box_size,
                                         const FractalDimensionOptions& options) {
  check_fractal_dimension_arguments(wrapped, options);
  return fractal_dimension(wrapped, unwrap_cluster(wrapped, box_size), box_size, options);
}

FractalDimensionResult fractal_dimension(std::span<const Vec2> wrapped, const UnwrappedCluster& un,
                                         double box_size, const FractalDimensionOptions& options) {
  FractalDimensionResult res;
  res.particles = wrapped.size();
  check_fractal_dimension_arguments(wrapped, options);
  if (un.position.size() != wrapped.size()) throw std::invalid_argument("fractal_dimension: unwrapped cluster of another size");
  res.components = un.components;
  res.wraps_around = un.wraps_around;
  res.periodic_distances = box_size > 0.0 && (un.wraps_around || options.distances == DistanceMode::periodic);
  // The lift is used for the centre of mass and the ranking even when the cluster wraps
  // around (then it is one of many lifts: good enough to tell centre from rim).
  res.centre_of_mass = mean_position(un.position);
  res.radius_of_gyration = gyration_radius(un.position, res.centre_of_mass);
  std::vector<double> d2(un.position.size());
  for (std::size_t i = 0; i < d2.size(); ++i) d2[i] = (un.position[i] - res.centre_of_mass).squaredNorm();
  res.max_radius = std::sqrt(*std::max_element(d2.begin(), d2.end()));

  double r_max = std::max(2.0 * options.r_min, options.r_max_over_gyration * res.radius_of_gyration);
  if (res.periodic_distances) r_max = std::max(2.0 * options.r_min, std::min(r_max, 0.5 * box_size));
  res.radius.resize(options.radii);
  const double log_min = std::log(options.r_min);
  const double step = (std::log(r_max) - log_min) / static_cast<double>(options.radii - 1);
  for (std::size_t j = 0; j < options.radii; ++j) res.radius[j] = std::exp(log_min + step * static_cast<double>(j));
  res.radius.back() = r_max;

  // Thirds by distance from the centre of mass (ties by index). The keys are sorted with
  // their indices, not the indices by a lookup of their keys: the lookups miss the cache.
  std::vector<std::uint32_t> order(d2.size());
  {
    std::vector<std::pair<double, std::uint32_t>> ranked(d2.size());
    for (std::size_t i = 0; i < d2.size(); ++i) ranked[i] = {d2[i], static_cast<std::uint32_t>(i)};
    tbb::parallel_sort(ranked.begin(), ranked.end());  // distinct (index): one order on any threads
    for (std::size_t i = 0; i < ranked.size(); ++i) order[i] = ranked[i].second;
  }
  const std::size_t third = std::max<std::size_t>(1, order.size() / 3);

  std::mt19937_64 rng(options.seed);
  const std::span<const Vec2> positions = res.periodic_distances ? std::span<const Vec2>(wrapped)
                                                                 : std::span<const Vec2>(un.position);
  const double metric_box = res.periodic_distances ? box_size : 0.0;
  auto pick = [&](std::size_t offset, std::size_t n) {
    std::vector<std::uint32_t> chosen = draw_distinct(rng, n, options.centres);
    if (offset != SIZE_MAX) {
      for (auto& c : chosen) c = order[offset + c];
    }
    return chosen;
  };
  res.all = count_and_fit(positions, pick(SIZE_MAX, order.size()), res.radius, metric_box, options.drop_largest);
  res.inner_third = count_and_fit(positions, pick(0, third), res.radius, metric_box, options.drop_largest);
  res.outer_third =
      count_and_fit(positions, pick(order.size() - third, third), res.radius, metric_box, options.drop_largest);
  return res;
}

std::vector<std::uint32_t> largest_cluster_members(std::span<const std::uint32_t> cluster_of) {
  if (cluster_of.empty()) return {};
  const std::uint32_t max_id = *std::max_element(cluster_of.begin(), cluster_of.end());
  std::vector<std::uint32_t> size(static_cast<std::size_t>(max_id) + 1, 0);
  for (std::uint32_t c : cluster_of) ++size[c];
  const auto best = static_cast<std::uint32_t>(std::max_element(size.begin(), size.end()) - size.begin());
  std::vector<std::uint32_t> members;
  members.reserve(size[best]);
  for (std::size_t i = 0; i < cluster_of.size(); ++i) {
    if (cluster_of[i] == best) members.push_back(static_cast<std::uint32_t>(i));
  }
  return members;
}

// ---------------------------------------------------------------------------------------

std::vector<ClusterShape> cluster_shapes(std::span<const Vec2> wrapped, std::span<const std::uint32_t> cluster_of,
                                         double box_size) {
  return cluster_shapes(wrapped, cluster_of, box_size, UINT32_MAX, UnwrappedCluster{});
}

std::vector<ClusterShape> cluster_shapes(std::span<const Vec2> wrapped, std::span<const std::uint32_t> cluster_of,
                                         double box_size, std::uint32_t known, const UnwrappedCluster& unwrapped) {
  if (wrapped.size() != cluster_of.size()) throw std::invalid_argument("cluster_shapes: length mismatch");
  std::vector<ClusterShape> shapes;
  if (wrapped.empty()) return shapes;
  // Counting sort of the particles by cluster id (ids are below the particle count in the
  // engine's outputs, but any id works).
  const std::uint32_t max_id = *std::max_element(cluster_of.begin(), cluster_of.end());
  std::vector<std::uint32_t> start(static_cast<std::size_t>(max_id) + 2, 0);
  for (std::uint32_t c : cluster_of) ++start[static_cast<std::size_t>(c) + 1];
  for (std::size_t c = 1; c < start.size(); ++c) start[c] += start[c - 1];
  std::vector<std::uint32_t> members(cluster_of.size());
  {
    std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < cluster_of.size(); ++i) members[fill[cluster_of[i]]++] = static_cast<std::uint32_t>(i);
  }
  std::vector<Vec2> group;
  for (std::size_t c = 0; c + 1 < start.size(); ++c) {
    const std::uint32_t b = start[c], e = start[c + 1];
    if (b == e) continue;
    const bool is_known = c == known && unwrapped.position.size() == e - b;
    group.clear();
    if (!is_known) {
      for (std::uint32_t k = b; k < e; ++k) group.push_back(wrapped[members[k]]);
    }
    ClusterShape s;
    s.cluster = static_cast<std::uint32_t>(c);
    s.size = e - b;
    if (s.size > 1) {
      const UnwrappedCluster computed = is_known ? UnwrappedCluster{} : unwrap_cluster(group, box_size);
      const UnwrappedCluster& un = is_known ? unwrapped : computed;
      s.radius_of_gyration = gyration_radius(un.position, mean_position(un.position));
      s.wraps_around = un.wraps_around;
    }
    shapes.push_back(s);
  }
  return shapes;
}

bool mass_radius_fits(const ClusterShape& s, std::uint32_t min_size, std::uint32_t max_size) {
  return s.size >= min_size && s.size <= max_size && !s.wraps_around && s.radius_of_gyration > 0.0;
}

MassRadiusResult mass_radius_dimension(std::span<const ClusterShape> shapes, std::uint32_t min_size,
                                       std::uint32_t max_size) {
  MassRadiusResult r;
  r.min_size = min_size;
  r.max_size = max_size;
  std::vector<double> rg, size;
  for (const ClusterShape& s : shapes) {
    if (mass_radius_fits(s, min_size, max_size)) {
      rg.push_back(s.radius_of_gyration);
      size.push_back(static_cast<double>(s.size));
      r.largest_used = std::max(r.largest_used, s.size);
    }
  }
  r.clusters = rg.size();
  r.fit = fit_power_law(rg, size);
  r.dimension = r.fit.exponent;
  r.error = r.fit.exponent_error;
  return r;
}

// ---------------------------------------------------------------------------------------

std::string ScalingRangeRule::describe() const {
  std::ostringstream s;
  s << "samples from " << 100.0 * lower_fraction << "% to " << 100.0 * upper_fraction
    << "% of the log-time span between mean cluster size >= " << min_mean_size << " and the last sample with >= "
    << min_clusters << " clusters";
  return s.str();
}

TimeSeriesFits fit_time_series(std::span<const double> time, std::span<const std::uint32_t> clusters,
                               std::span<const double> mean_cluster_size, std::span<const double> kinetic_energy,
                               const ScalingRangeRule& rule) {
  const std::size_t n = time.size();
  if (clusters.size() != n || mean_cluster_size.size() != n || kinetic_energy.size() != n) {
    throw std::invalid_argument("fit_time_series: columns differ in length");
  }
  // Mean size only grows and the cluster count only falls, so the span is one contiguous
  // run of samples: from the first that passes both tests to the last.
  std::size_t span_first = n, span_last = n;
  for (std::size_t i = 0; i < n; ++i) {
    if (time[i] > 0.0 && mean_cluster_size[i] >= rule.min_mean_size && clusters[i] >= rule.min_clusters) {
      if (span_first == n) span_first = i;
      span_last = i;
    }
  }
  std::size_t first = 0, last = 0;
  if (span_first != n) {
    const double log_a = std::log(time[span_first]), log_b = std::log(time[span_last]);
    const double lo = log_a + rule.lower_fraction * (log_b - log_a);
    const double hi = log_a + rule.upper_fraction * (log_b - log_a);
    // A relative slack so that a sample lying on a bound by construction is kept.
    const double slack = 1e-9 * std::max(1.0, std::abs(log_b - log_a));
    first = span_last + 1;
    for (std::size_t i = span_first; i <= span_last; ++i) {
      const double l = std::log(time[i]);
      if (l >= lo - slack && l <= hi + slack) {
        if (first == span_last + 1) first = i;
        last = i + 1;
      }
    }
    if (last == 0) first = 0;
  }
  TimeSeriesFits f;
  f.mean_cluster_size = fit_power_law(time, mean_cluster_size, first, last);
  f.kinetic_energy = fit_power_law(time, kinetic_energy, first, last);
  f.z = f.mean_cluster_size.exponent;
  f.delta = -f.kinetic_energy.exponent;
  return f;
}

}  // namespace fractal
