// Observables of a finished (or stopped) run, computed from its outputs: power-law fits,
// the fractal dimension of a cluster by the paper's counting method (§3.2), and the
// mass-radius relation over clusters. Pure functions; every sum runs in a fixed order and
// every random choice comes from a seeded mt19937_64, so a result depends on its inputs only.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fractal/particle_state.hpp"
#include "fractal/vec.hpp"

namespace fractal {

// ---------------------------------------------------------------------------------------
// Power laws

// y = prefactor * x^exponent, fitted by ordinary least squares of log y on log x.
struct PowerLawFit {
  double exponent = 0.0;
  double prefactor = 0.0;
  double exponent_error = 0.0;  // standard error of the slope (NaN with fewer than 3 points)
  std::size_t first = 0;        // index range [first, last) of the input that was offered
  std::size_t last = 0;
  std::size_t points = 0;       // points used: those in the range with x > 0 and y > 0
  double x_min = 0.0;           // smallest and largest x of the points used
  double x_max = 0.0;

  bool valid() const { return points >= 2; }
};

// Fits over indices [first, last) (clamped to the input); points with x <= 0 or y <= 0 are
// skipped. With fewer than two points the fit is invalid and its numbers are NaN.
PowerLawFit fit_power_law(std::span<const double> x, std::span<const double> y, std::size_t first,
                          std::size_t last);
inline PowerLawFit fit_power_law(std::span<const double> x, std::span<const double> y) {
  return fit_power_law(x, y, 0, x.size());
}

// ---------------------------------------------------------------------------------------
// Unwrapping

// Particles at this distance or closer are in contact (merged pairs sit at 1 up to round-off).
inline constexpr double kContactDistance = 1.0 + 1e-6;

struct UnwrappedCluster {
  std::vector<Vec2> position;   // same order as the input; connected through contacts
  std::size_t components = 0;   // connected components of the contact graph (1 for a cluster)
  // The contact graph closes a loop around the torus (the cluster touches its own periodic
  // image): no unwrapped frame exists, distances must then be taken periodically.
  bool wraps_around = false;
};

// Lifts the wrapped positions of one cluster's particles into the plane by walking its
// contact graph breadth-first from the first particle (which keeps its position), each
// neighbour placed at the minimum image of its contact. A cluster larger than the box comes
// out whole. Extra components (not a real cluster) are each placed at the minimum image of
// their first particle relative to the first particle. O(M log M) for M particles (a sorted
// grid of unit cells, so memory does not depend on the box size).
UnwrappedCluster unwrap_cluster(std::span<const Vec2> wrapped, double box_size);

// ---------------------------------------------------------------------------------------
// Fractal dimension by counting (the paper's method)

// How distances between particles of the cluster are measured.
enum class DistanceMode : std::uint8_t {
  // Euclidean in the unwrapped frame: the cluster itself, also when it is larger than the
  // box; periodic only if the cluster touches its own image (no unwrapped frame exists).
  unwrapped,
  // Minimum image in the box, r_max capped at L/2: counts the periodic images too, i.e. the
  // density of the periodic system around each centre (a box-filling cluster gives 2).
  periodic,
};

struct FractalDimensionOptions {
  std::uint32_t centres = 10;     // K randomly chosen particles of the cluster, per centre set
  std::uint64_t seed = 1;         // of the mt19937_64 that picks them
  std::size_t radii = 16;         // log-spaced radii from r_min to r_max
  double r_min = 2.0;
  // r_max = this times the cluster's radius of gyration, at least 2 r_min.
  double r_max_over_gyration = 1.0;
  std::size_t drop_largest = 2;   // radii left out of the fit at the large end (finite size)
  DistanceMode distances = DistanceMode::unwrapped;
};

// N(r) around a set of centres and the dimension fitted to it.
struct CountingResult {
  std::vector<std::uint32_t> centres;  // indices (into the cluster's particle list)
  // counts[k][j]: particles within radius[j] of centre k (the centre itself included).
  std::vector<std::vector<std::uint32_t>> counts;
  std::vector<double> mean_count;      // over centres
  std::vector<double> std_count;       // sample standard deviation over centres (0 for K = 1)
  PowerLawFit fit;                     // mean_count against radius, largest radii left out
  double dimension = 0.0;              // fit.exponent
  // Error of the dimension: standard deviation over centres of the per-centre fitted slopes,
  // divided by sqrt(K) (NaN for K = 1). fit.exponent_error is the regression error of the
  // fit to the mean counts, reported alongside.
  double error = 0.0;
  std::vector<double> centre_dimensions;  // per-centre fitted slopes, same fit range
};

struct FractalDimensionResult {
  std::size_t particles = 0;
  Vec2 centre_of_mass{0.0, 0.0};
  double radius_of_gyration = 0.0;
  double max_radius = 0.0;          // largest distance of a particle from the centre of mass
  bool wraps_around = false;        // the cluster touches its own periodic image
  bool periodic_distances = false;  // distances were minimum-image (mode periodic, or wraps_around)
  std::size_t components = 0;
  std::vector<double> radius;       // the log-spaced radii
  CountingResult all;               // centres anywhere in the cluster
  CountingResult inner_third;       // centres among the third of particles nearest the CoM
  CountingResult outer_third;       // centres among the third farthest from it
};

// Counts particles within each radius of each centre. positions are unwrapped (Euclidean
// distances) unless box_size > 0, then distances are minimum-image. O(K M), a particle
// costs one look-up in a table of the distances' leading bits (RadiusBins).
std::vector<std::vector<std::uint32_t>> count_within_radii(std::span<const Vec2> positions,
                                                           std::span<const std::uint32_t> centres,
                                                           std::span<const double> radius, double box_size);

// The paper's fractal dimension of one cluster given its particles' wrapped positions in a
// box of side box_size (box_size = 0: positions are already in the plane, no periodicity).
// The cluster is unwrapped first (for its centre of mass, radius of gyration and thirds).
// With DistanceMode::unwrapped distances are Euclidean in the unwrapped frame: these are the
// minimum-image distances for every pair closer than L/2 of a cluster smaller than L/2, and
// stay right when the cluster is larger. Distances are minimum-image, r_max capped at L/2,
// in mode periodic or when the cluster touches its own image. Each centre set draws K distinct centres from one mt19937_64 stream
// (all, then inner, then outer), index = floor(u * n / 2^64) for a 64-bit draw u.
FractalDimensionResult fractal_dimension(std::span<const Vec2> wrapped, double box_size,
                                         const FractalDimensionOptions& options = {});
// The same from the cluster already unwrapped (unwrap_cluster(wrapped, box_size)), for
// callers that measure it more than once (both distance modes): at N = 10^6 an unwrap takes
// most of a second.
FractalDimensionResult fractal_dimension(std::span<const Vec2> wrapped, const UnwrappedCluster& unwrapped,
                                         double box_size, const FractalDimensionOptions& options = {});

// The particles of the largest cluster (lowest id among equals), in particle-id order.
std::vector<std::uint32_t> largest_cluster_members(std::span<const std::uint32_t> cluster_of);

// ---------------------------------------------------------------------------------------
// Mass-radius over clusters

struct ClusterShape {
  std::uint32_t cluster = 0;     // cluster id
  std::uint32_t size = 0;
  double radius_of_gyration = 0.0;  // of the particle centres, in the unwrapped frame
  bool wraps_around = false;        // touches its own image: Rg is not meaningful
};

// Size and radius of gyration of every cluster (ordered by cluster id). O(N log N).
std::vector<ClusterShape> cluster_shapes(std::span<const Vec2> wrapped, std::span<const std::uint32_t> cluster_of,
                                         double box_size);
// The same, with cluster `known` already unwrapped: `unwrapped` is unwrap_cluster of its
// members' positions in particle-id order (as largest_cluster_members lists them), which is
// what the function would compute itself. The largest cluster of a late state is most of
// the work otherwise.
std::vector<ClusterShape> cluster_shapes(std::span<const Vec2> wrapped, std::span<const std::uint32_t> cluster_of,
                                         double box_size, std::uint32_t known, const UnwrappedCluster& unwrapped);

struct MassRadiusResult {
  PowerLawFit fit;          // size = prefactor * Rg^d_f over the clusters used
  double dimension = 0.0;   // fit.exponent
  double error = 0.0;       // fit.exponent_error (regression error)
  std::uint32_t min_size = 0;
  std::uint32_t max_size = 0;
  std::size_t clusters = 0;  // clusters used
  std::uint32_t largest_used = 0;  // the size of the largest of them (0 for none)
};

// Whether mass_radius_dimension(…, min_size, max_size) fits cluster s: its size in range, not
// wrapping around the torus, Rg > 0.
bool mass_radius_fits(const ClusterShape& s, std::uint32_t min_size, std::uint32_t max_size);

// Fits size ∝ Rg^d_f over the clusters with min_size <= size <= max_size that do not wrap
// around the torus (the caller picks
// the range: small clusters are not yet fractal, the largest few are finite-size limited).
MassRadiusResult mass_radius_dimension(std::span<const ClusterShape> shapes, std::uint32_t min_size,
                                       std::uint32_t max_size);

// ---------------------------------------------------------------------------------------
// Time series

// Which samples of the time series show the scaling regime ("the middle part of the run").
// The aggregation span runs from the first sample where at least half of the particles have
// merged (mean cluster size >= min_mean_size) to the last one with at least min_clusters
// clusters left (the last few merges are finite-size noise). The fit uses the samples
// between lower_fraction and upper_fraction of that span in log t.
struct ScalingRangeRule {
  double min_mean_size = 2.0;
  std::uint32_t min_clusters = 10;
  double lower_fraction = 0.1;
  double upper_fraction = 0.9;
  std::string describe() const;
};

struct TimeSeriesFits {
  PowerLawFit mean_cluster_size;  // exponent z
  PowerLawFit kinetic_energy;     // exponent -delta
  double z = 0.0;
  double delta = 0.0;
};

// time, clusters, mean size, kinetic energy per particle: equal lengths.
TimeSeriesFits fit_time_series(std::span<const double> time, std::span<const std::uint32_t> clusters,
                               std::span<const double> mean_cluster_size,
                               std::span<const double> kinetic_energy, const ScalingRangeRule& rule = {});

}  // namespace fractal
