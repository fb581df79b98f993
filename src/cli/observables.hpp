// The observables of a run as JSON, measured from a configuration and a time series held in
// memory: what `fractal-ed analyze` writes to analysis.json (from the files) and what
// `simulate` puts under "observables" in summary.json (from the run), one code path for both.
// Serial, fixed-order sums and seeded centres: the same inputs give the same bytes.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <vector>

#include "fractal/analysis.hpp"
#include "fractal/vec.hpp"

namespace fractal::cli {

// A configuration: wrapped positions and cluster ids, one per particle (row = particle id).
struct Configuration {
  std::span<const Vec2> position;
  std::span<const std::uint32_t> cluster_of;
  double box_size = 0.0;
};

// The time-series columns, equal lengths.
struct SeriesColumns {
  std::span<const double> time;
  std::span<const std::uint32_t> clusters;
  std::span<const double> mean_cluster_size;
  std::span<const double> kinetic_energy;
};

struct Observables {
  std::vector<std::uint32_t> largest;         // members of the largest cluster
  FractalDimensionResult fractal;             // unwrapped distances (the cluster itself)
  FractalDimensionResult fractal_periodic;    // minimum-image distances (cluster and images)
  MassRadiusResult mass_radius;               // over the clusters of the configuration
  bool mass_radius_ok = false;                // enough clusters for a fit
  ScalingRangeRule rule;
  TimeSeriesFits series;
  // fractal_dimension, cluster_mass_radius, scaling_range_rule, mean_cluster_size,
  // kinetic_energy: the keys of analysis.json, in its order.
  nlohmann::ordered_json json;
};

// Below this many particles a cluster spans too little of a decade in r for its fractal
// dimension to mean anything: the numbers are still given, flagged "too_small" in the JSON
// (and the banners of simulate and analyze say so instead of quoting them).
inline constexpr std::size_t kMinFractalDimensionSize = 100;
// Whether a banner quotes the largest cluster's d_f (see kMinFractalDimensionSize).
inline bool fractal_dimension_reportable(const Observables& o) {
  return o.largest.size() >= kMinFractalDimensionSize && o.fractal.all.fit.valid();
}
inline constexpr const char* kTooSmallForFractalDimension = "too small for d_f (under 100 particles)";

// `fractal-ed analyze`'s --centres and --seed defaults, which simulate uses for its summary.
inline constexpr std::uint32_t kDefaultCentres = 10;
inline constexpr std::uint64_t kDefaultCentreSeed = 1;

// The fractal dimension of the largest cluster (K = centres, mt19937_64(seed)), the
// mass-radius fit over the configuration's clusters and the power laws of the time series.
// With `shapes`, also every cluster's shape (cluster id order), as the mass-radius fit saw it.
Observables measure_observables(const Configuration& configuration, const SeriesColumns& series,
                                std::uint32_t centres, std::uint64_t seed,
                                std::vector<ClusterShape>* shapes = nullptr);

// Mass-radius over the clusters of one configuration (a snapshot, say) as JSON: d_f with its
// error and fit range, or d_f null with the reason. With `shapes`, also every cluster's
// shape (cluster id order), for analyze's clusters.csv.
nlohmann::ordered_json cluster_mass_radius_json(const Configuration& configuration,
                                                std::vector<ClusterShape>* shapes = nullptr);

// The clusters the mass-radius fit takes: at least this many particles (smaller ones are
// lattice-like, not fractal), not closing around the box (mass_radius_fits()).
inline constexpr std::uint32_t kMinMassRadiusSize = 10;
bool in_mass_radius_fit(const ClusterShape& shape);

}  // namespace fractal::cli
