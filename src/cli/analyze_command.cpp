// `fractal-ed analyze OUTDIR`: reads a run's outputs, measures the fractal dimension of the
// largest cluster by the paper's counting method (centres anywhere, in the inner third and in
// the outer third), the mass-radius relation over the clusters present, and the power laws
// of the time series; writes OUTDIR/analysis.json, OUTDIR/mass_radius.csv and OUTDIR/clusters.csv
// atomically.
#include "analyze_command.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string_view>
#include <vector>

#include "fractal/analysis.hpp"
#include "fractal/initial_state.hpp"
#include "fractal/output_files.hpp"
#include "observables.hpp"

namespace fractal::cli {

namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

// A CSV file read into named numeric columns (header required, columns in any order,
// extra columns ignored). Every error names the file and, where there is one, the line.
struct CsvColumns {
  std::vector<std::vector<double>> column;  // in the order the caller asked for
  std::vector<std::size_t> line;            // file line of each row, for messages
  std::size_t rows = 0;
};

std::string read_whole_file(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw InputError(path + ": no such file");
  if (fs::is_directory(path, ec)) throw InputError(path + ": is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open for reading");
  std::ostringstream s;
  s << in.rdbuf();
  if (in.bad()) throw InputError(path + ": read failed");
  return std::move(s).str();
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

CsvColumns read_csv(const std::string& path, const std::vector<std::string>& names) {
  const std::string text = read_whole_file(path);
  CsvColumns out;
  out.column.resize(names.size());
  std::size_t pos = 0, line_number = 0, width = 0;
  std::vector<std::size_t> index_of(names.size(), SIZE_MAX);
  std::vector<std::string_view> fields;
  bool header_seen = false;
  if (text.starts_with("\xEF\xBB\xBF")) pos = 3;  // a UTF-8 byte order mark, as --initial reads
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string::npos) end = text.size();
    const std::string_view line = trim(std::string_view(text).substr(pos, end - pos));
    pos = end + 1;
    ++line_number;
    if (line.empty()) continue;
    fields.clear();
    for (std::size_t start = 0;;) {
      const std::size_t comma = line.find(',', start);
      fields.push_back(trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
      if (comma == std::string_view::npos) break;
      start = comma + 1;
    }
    const std::string where = path + ":" + std::to_string(line_number) + ": ";
    if (!header_seen) {
      header_seen = true;
      width = fields.size();
      for (std::string_view& name : fields) {  // "x" as R's write.csv and Python's csv quote names
        if (name.size() >= 2 && name.front() == '"' && name.back() == '"') name = name.substr(1, name.size() - 2);
      }
      for (std::size_t k = 0; k < names.size(); ++k) {
        for (std::size_t f = 0; f < fields.size(); ++f) {
          if (fields[f] == names[k]) index_of[k] = f;
        }
        if (index_of[k] == SIZE_MAX) throw InputError(where + "header lacks column '" + names[k] + "'");
      }
      continue;
    }
    if (fields.size() != width) {
      throw InputError(where + "expected " + std::to_string(width) + " fields, found " + std::to_string(fields.size()));
    }
    for (std::size_t k = 0; k < names.size(); ++k) {
      const std::string_view field = without_plus_sign(fields[index_of[k]]);
      double value = 0.0;
      const auto [ptr, ec] = std::from_chars(field.data(), field.data() + field.size(), value);
      if (ec != std::errc() || ptr != field.data() + field.size() || field.empty()) {
        throw InputError(where + "column '" + names[k] + "': '" + escape_control_bytes(field.substr(0, 40)) + (field.size() > 40 ? "...' is not a number" : "' is not a number"));
      }
      if (!std::isfinite(value)) throw InputError(where + "column '" + names[k] + "' is not finite");
      out.column[k].push_back(value);
    }
    out.line.push_back(line_number);
    ++out.rows;
  }
  if (!header_seen) throw InputError(path + ": empty file (expected a header)");
  return out;
}

// A value of summary.json, checked for presence and type.
double json_number(const ordered_json& j, const char* key, const std::string& path) {
  if (!j.contains(key) || !j[key].is_number()) throw InputError(path + ": missing or non-numeric '" + key + "'");
  return j[key].get<double>();
}

bool integral_in_range(double v, double limit) { return v >= 0.0 && v < limit && v == std::floor(v); }

// A configuration file (final.csv or a snapshot CSV): positions and cluster ids, one row per
// particle, ids in [0, n).
struct ConfigurationFile {
  std::vector<Vec2> position;
  std::vector<std::uint32_t> cluster_of;
};

ConfigurationFile read_configuration(const std::string& path, const char* id_column, double box,
                                     std::size_t expected_rows) {
  const CsvColumns csv = read_csv(path, {id_column, "x", "y", "cluster"});
  const std::size_t n = csv.rows;
  if (n == 0) throw InputError(path + ": no particles");
  if (expected_rows != 0 && expected_rows != n) {
    throw InputError(path + ": " + std::to_string(n) + " rows but summary.json says " +
                     std::to_string(expected_rows) + " particles");
  }
  ConfigurationFile c;
  c.position.resize(n);
  c.cluster_of.resize(n);
  std::vector<std::uint8_t> seen(n, 0);
  const double limit = static_cast<double>(n);
  for (std::size_t row = 0; row < n; ++row) {
    const double id = csv.column[0][row], cluster = csv.column[3][row];
    const std::string where = path + ":" + std::to_string(csv.line[row]) + ": ";
    if (!integral_in_range(id, limit)) throw InputError(where + id_column + " must be an integer in [0, N)");
    if (!integral_in_range(cluster, limit)) throw InputError(where + "cluster must be a particle id in [0, N)");
    const auto i = static_cast<std::size_t>(id);
    if (seen[i]) throw InputError(where + id_column + " " + std::to_string(i) + " appears twice");
    seen[i] = 1;
    c.position[i] = wrap(Vec2(csv.column[1][row], csv.column[2][row]), box);
    c.cluster_of[i] = static_cast<std::uint32_t>(cluster);
  }
  return c;
}

std::string plus_minus(double value, double error) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.3f ± %.3f", value, error);
  return buffer;
}

}  // namespace

int run_analyze(const std::string& out_dir, std::uint32_t centres, std::uint64_t seed) {
  std::error_code ec;
  if (!fs::is_directory(out_dir, ec)) throw InputError(out_dir + ": no such directory");
  if (centres < 1) throw InputError("--centres must be at least 1");
  const std::string dir = out_dir + "/";
  for (const char* name : {"mass_radius.csv", "clusters.csv", "analysis.json"}) check_writable("outdir", dir + name);  // before any is read

  // summary.json: the box and the run's parameters.
  const std::string summary_path = dir + "summary.json";
  ordered_json summary;
  try {
    summary = ordered_json::parse(read_whole_file(summary_path));
  } catch (const ordered_json::parse_error& e) {
    std::string what = e.what();
    std::replace(what.begin(), what.end(), '\n', ' ');
    throw InputError(summary_path + ": not valid JSON (" + what + ")");
  }
  if (!summary.is_object()) throw InputError(summary_path + ": expected a JSON object");
  const double box = json_number(summary, "box_size", summary_path);
  if (!(box > 0.0) || !std::isfinite(box)) throw InputError(summary_path + ": 'box_size' must be positive and finite");

  // final.csv: positions and cluster ids, one row per particle.
  const std::string final_path = dir + "final.csv";
  std::size_t expected = 0;
  if (summary.contains("particles") && summary["particles"].is_number_unsigned()) {
    expected = static_cast<std::size_t>(summary["particles"].get<std::uint64_t>());
  }
  const ConfigurationFile fin = read_configuration(final_path, "id", box, expected);
  const std::size_t n = fin.position.size();

  // timeseries.csv: the aggregation's log-spaced samples.
  const std::string series_path = dir + "timeseries.csv";
  const CsvColumns ts =
      read_csv(series_path, {"time", "clusters", "mean_cluster_size", "kinetic_energy_per_particle"});
  std::vector<std::uint32_t> series_clusters(ts.rows);
  for (std::size_t i = 0; i < ts.rows; ++i) {
    if (!integral_in_range(ts.column[1][i], 4294967296.0)) {
      throw InputError(series_path + ":" + std::to_string(ts.line[i]) + ": clusters must be a non-negative integer");
    }
    series_clusters[i] = static_cast<std::uint32_t>(ts.column[1][i]);
  }

  // Every cluster's shape, of the final state and of each snapshot, and whether a mass-radius
  // fit was made over them: clusters.csv, from which the fits can be drawn again.
  struct Shapes {
    std::string configuration;
    std::vector<ClusterShape> clusters;
    bool fitted = false;
  };
  std::vector<Shapes> shapes(1, {"final.csv", {}, false});
  const Observables obs =
      measure_observables({fin.position, fin.cluster_of, box},
                          {ts.column[0], series_clusters, ts.column[2], ts.column[3]}, centres, seed, &shapes[0].clusters);
  shapes[0].fitted = obs.mass_radius_ok;
  const FractalDimensionResult& fd = obs.fractal;
  const FractalDimensionResult& fd_periodic = obs.fractal_periodic;
  const MassRadiusResult& mr = obs.mass_radius;
  const TimeSeriesFits& tf = obs.series;

  // N(r) table.
  // Both files staged and put in place together: a failure leaves the earlier pair whole.
  StagedFiles staged;
  staged.write(dir + "mass_radius.csv", [&](std::ostream& out) {
    out << "r,mean_count,std_count,inner_mean_count,inner_std_count,outer_mean_count,outer_std_count\n";
    for (std::size_t j = 0; j < fd.radius.size(); ++j) {
      out << format_double(fd.radius[j]) << ',' << format_double(fd.all.mean_count[j]) << ','
          << format_double(fd.all.std_count[j]) << ',' << format_double(fd.inner_third.mean_count[j]) << ','
          << format_double(fd.inner_third.std_count[j]) << ',' << format_double(fd.outer_third.mean_count[j]) << ','
          << format_double(fd.outer_third.std_count[j]) << '\n';
    }
  });

  // Mass-radius over the clusters of each snapshot summary.json lists (simulate
  // --snapshots-at-clusters / --snapshots-at-times), the same numbers simulate reports.
  ordered_json snapshots = ordered_json::array();
  if (summary.contains("snapshots") && summary["snapshots"].is_array()) {
    for (const ordered_json& entry : summary["snapshots"]) {
      if (!entry.is_object() || !entry.contains("csv") || !entry["csv"].is_string()) {
        throw InputError(summary_path + ": 'snapshots' entries need a 'csv' file name");
      }
      const std::string file = entry["csv"].get<std::string>();
      const ConfigurationFile snap = read_configuration(dir + file, "particle", box, n);
      ordered_json item = {{"csv", file}};
      for (const char* key : {"clusters", "time"}) {
        if (entry.contains(key)) item[key] = entry[key];
      }
      Shapes& these = shapes.emplace_back(Shapes{file, {}, false});
      item["cluster_mass_radius"] = cluster_mass_radius_json({snap.position, snap.cluster_of, box}, &these.clusters);
      these.fitted = !item["cluster_mass_radius"]["d_f"].is_null();
      snapshots.push_back(std::move(item));
    }
  }

  ordered_json source = {{"particles", n}, {"box_size", box}};
  for (const char* key : {"packing_fraction", "seed", "lattice", "final_time", "clusters", "stop"}) {
    if (summary.contains(key)) source[key] = summary[key];
  }
  ordered_json analysis = {
      {"version", FRACTAL_VERSION},
      {"source", source},
      {"mean_speed_initial", summary.contains("mean_speed_initial") ? summary["mean_speed_initial"] : ordered_json()},
  };
  for (const auto& item : obs.json.items()) analysis[item.key()] = item.value();
  analysis["snapshots"] = std::move(snapshots);
  staged.write(dir + "clusters.csv", [&](std::ostream& out) {
    out << "configuration,cluster,size,radius_of_gyration,wraps_around,in_fit\n";
    for (const Shapes& these : shapes) {
      for (const ClusterShape& s : these.clusters) {
        out << these.configuration << ',' << s.cluster << ',' << s.size << ',' << format_double(s.radius_of_gyration)
            << ',' << (s.wraps_around ? 1 : 0) << ',' << (these.fitted && in_mass_radius_fit(s) ? 1 : 0) << '\n';
      }
    }
  });
  staged.write(dir + "analysis.json", [&](std::ostream& out) { out << analysis.dump(2) << '\n'; });
  staged.commit();

  std::string mass_radius_text =
      obs.mass_radius_ok ? "Mass-radius over " + std::to_string(mr.clusters) + " clusters of " +
                           std::to_string(mr.min_size) + "-" + std::to_string(mr.largest_used) +
                           " particles: d_f = " + plus_minus(mr.dimension, mr.error) + ". "
                     : "Mass-radius over clusters: too few clusters left in final.csv. ";
  std::string series_text = tf.mean_cluster_size.valid()
                                ? "Mean cluster size ∝ t^z with z = " +
                                      plus_minus(tf.z, tf.mean_cluster_size.exponent_error) +
                                      " and kinetic energy ∝ t^-δ with δ = " +
                                      plus_minus(tf.delta, tf.kinetic_energy.exponent_error) + " over t in [" +
                                      format_double(tf.mean_cluster_size.x_min) + ", " +
                                      format_double(tf.mean_cluster_size.x_max) + "] (" +
                                      std::to_string(tf.mean_cluster_size.points) + " samples: " +
                                      obs.rule.describe() + "). "
                                : "Time series: too few samples in the scaling range (" + obs.rule.describe() + "). ";
  // (analysis.json still has the numbers of a cluster too small for them, flagged too_small.)
  std::string dimension_text = std::string("Fractal dimension: ") + kTooSmallForFractalDimension + ". ";
  if (fractal_dimension_reportable(obs)) {
    char buffer[512];
    std::snprintf(buffer, sizeof buffer,
                  "Fractal dimension d_f = %s from %zu centres (%s distances, fit over r in [%.3g, %.3g] d, %zu radii; "
                  "regression error %.3f); inner third %s, outer third %s; periodic distances %s. ",
                  plus_minus(fd.all.dimension, fd.all.error).c_str(), fd.all.centres.size(),
                  fd.periodic_distances ? "periodic" : "unwrapped", fd.all.fit.x_min, fd.all.fit.x_max,
                  fd.all.fit.points, fd.all.fit.exponent_error,
                  plus_minus(fd.inner_third.dimension, fd.inner_third.error).c_str(),
                  plus_minus(fd.outer_third.dimension, fd.outer_third.error).c_str(),
                  plus_minus(fd_periodic.all.dimension, fd_periodic.all.error).c_str());
    dimension_text = buffer;
  }
  std::printf(
      "fractal-ed analyze %s: largest cluster %zu of %zu particles (radius of gyration %.4g d). %s%s%sWrote "
      "analysis.json, mass_radius.csv and clusters.csv.\n",
      out_dir.c_str(), obs.largest.size(), n, fd.radius_of_gyration, dimension_text.c_str(), mass_radius_text.c_str(),
      series_text.c_str());
  return 0;
}

}  // namespace fractal::cli
