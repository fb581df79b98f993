// Observables as JSON (observables.hpp): the analysis library's results with their fit
// ranges, errors and the rules that chose them.
#include "observables.hpp"

#include <algorithm>

namespace fractal::cli {

namespace {

using nlohmann::ordered_json;

// Mass-radius over clusters: clusters of at least kMinMassRadiusSize particles, all sizes
// above; at least 5 of them spanning a factor of 4 in size.
constexpr std::size_t kMinMassRadiusClusters = 5;

ordered_json fit_json(const PowerLawFit& f) {
  return {{"points", f.points}, {"x_min", f.x_min}, {"x_max", f.x_max}, {"exponent", f.exponent},
          {"exponent_error", f.exponent_error}, {"prefactor", f.prefactor}};
}

ordered_json counting_json(const CountingResult& c) {
  return {{"d_f", c.dimension}, {"error", c.error}, {"fit_error", c.fit.exponent_error}, {"centres", c.centres}};
}

ordered_json dimension_json(const FractalDimensionResult& r) {
  return {{"distances", r.periodic_distances ? "periodic" : "unwrapped"},
          {"radii", r.radius},
          {"fit_range", {r.all.fit.x_min, r.all.fit.x_max}},
          {"fit_points", r.all.fit.points},
          {"d_f", r.all.dimension},
          {"error", r.all.error},
          {"fit_error", r.all.fit.exponent_error},
          {"centre_indices", r.all.centres},
          {"inner_third", counting_json(r.inner_third)},
          {"outer_third", counting_json(r.outer_third)}};
}

struct MassRadius {
  MassRadiusResult fit;
  bool ok = false;
  ordered_json json;
};

// `largest` and `unwrapped`, when given: the largest cluster's id and its unwrapped members
// (in particle-id order), so that it is not unwrapped twice.
MassRadius mass_radius(const Configuration& c, std::uint32_t largest = UINT32_MAX,
                       const UnwrappedCluster& unwrapped = {}, std::vector<ClusterShape>* shapes_out = nullptr) {
  MassRadius m;
  std::vector<ClusterShape> shapes = cluster_shapes(c.position, c.cluster_of, c.box_size, largest, unwrapped);
  // The span of sizes is that of the clusters fitted: not of one that closes around the box,
  // which is left out (a box-closing chain of 60 beside chains of 10-14 was once reported as
  // a fit over 10-60).
  m.fit = mass_radius_dimension(shapes, kMinMassRadiusSize, UINT32_MAX);
  m.ok = m.fit.clusters >= kMinMassRadiusClusters && m.fit.fit.valid() && m.fit.largest_used >= 4 * kMinMassRadiusSize;
  if (m.ok) {
    m.json = {{"d_f", m.fit.dimension},
              {"error", m.fit.error},
              {"clusters", m.fit.clusters},
              {"min_size", m.fit.min_size},
              {"max_size", m.fit.largest_used},
              {"fit_range_radius_of_gyration", {m.fit.fit.x_min, m.fit.fit.x_max}},
              {"rule", "size = A Rg^d_f by least squares in log-log over every cluster of at least 10 "
                       "particles that does not wrap around the box; Rg of the particle centres, unwrapped"}};
  } else {
    m.json = {{"d_f", nullptr},
              {"clusters", m.fit.clusters},
              {"reason", "needs at least 5 clusters of 10 or more particles, the largest of 40 or more (take a "
                         "snapshot while many clusters are left: simulate --snapshots-at-clusters 100)"}};
  }
  if (shapes_out != nullptr) *shapes_out = std::move(shapes);
  return m;
}

ordered_json exponent_json(const char* name, double value, const PowerLawFit& fit) {
  return {{name, value}, {"error", fit.exponent_error}, {"fit_range", {fit.x_min, fit.x_max}}, {"fit", fit_json(fit)}};
}

}  // namespace

bool in_mass_radius_fit(const ClusterShape& shape) { return mass_radius_fits(shape, kMinMassRadiusSize, UINT32_MAX); }

ordered_json cluster_mass_radius_json(const Configuration& configuration, std::vector<ClusterShape>* shapes) {
  return mass_radius(configuration, UINT32_MAX, {}, shapes).json;
}

Observables measure_observables(const Configuration& c, const SeriesColumns& series, std::uint32_t centres,
                                std::uint64_t seed, std::vector<ClusterShape>* shapes) {
  Observables o;
  // Fractal dimension of the largest cluster: unwrapped distances (the cluster itself) and,
  // for comparison with dense runs, periodic distances (the cluster and its images).
  o.largest = largest_cluster_members(c.cluster_of);
  std::vector<Vec2> cluster_position;
  cluster_position.reserve(o.largest.size());
  for (std::uint32_t i : o.largest) cluster_position.push_back(c.position[i]);
  FractalDimensionOptions options;
  options.centres = centres;
  options.seed = seed;
  const UnwrappedCluster unwrapped = unwrap_cluster(cluster_position, c.box_size);  // once, for both
  o.fractal = fractal_dimension(cluster_position, unwrapped, c.box_size, options);
  options.distances = DistanceMode::periodic;
  o.fractal_periodic = fractal_dimension(cluster_position, unwrapped, c.box_size, options);

  MassRadius m = o.largest.empty() ? mass_radius(c, UINT32_MAX, {}, shapes)
                                   : mass_radius(c, c.cluster_of[o.largest.front()], unwrapped, shapes);
  o.mass_radius = m.fit;
  o.mass_radius_ok = m.ok;

  o.series = fit_time_series(series.time, series.clusters, series.mean_cluster_size, series.kinetic_energy, o.rule);

  ordered_json fractal = {
      {"method", "particles within radius r of K distinct random particles of the largest cluster; r log-spaced "
                 "from 2 to the larger of 4 and the radius of gyration (at most L/2 with periodic distances); least squares of log mean N(r) on log r leaving out the two "
                 "largest radii; error = spread of the per-centre slopes / sqrt(K), fit_error = regression error"},
      {"cluster", o.largest.empty() ? 0u : c.cluster_of[o.largest.front()]},
      {"cluster_size", o.largest.size()},
      {"too_small", o.largest.size() < kMinFractalDimensionSize},
      {"centres", centres},
      {"centres_used", o.fractal.all.centres.size()},
      {"seed", seed},
      {"radius_of_gyration", o.fractal.radius_of_gyration},
      {"max_radius", o.fractal.max_radius},
      {"wraps_around", o.fractal.wraps_around},
      {"contact_components", o.fractal.components},
  };
  const ordered_json unwrapped_json = dimension_json(o.fractal);  // named: items() must not outlive it
  for (const auto& item : unwrapped_json.items()) fractal[item.key()] = item.value();
  fractal["periodic"] = dimension_json(o.fractal_periodic);

  o.json = {
      {"fractal_dimension", fractal},
      {"cluster_mass_radius", std::move(m.json)},
      {"scaling_range_rule", o.rule.describe()},
      {"mean_cluster_size", exponent_json("z", o.series.z, o.series.mean_cluster_size)},
      {"kinetic_energy", exponent_json("delta", o.series.delta, o.series.kinetic_energy)},
  };
  return o;
}

}  // namespace fractal::cli
