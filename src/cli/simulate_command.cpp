// simulate: initial state -> thermalization (elastic) -> aggregation (sticking) -> outputs.
#include "simulate_command.hpp"

#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "fractal/archive.hpp"
#include "fractal/checkpoint.hpp"
#include "fractal/output_files.hpp"
#include "fractal/release_pages.hpp"
#include "fractal/simulation.hpp"
#include "fractal/spatial_order.hpp"
#include "huge_pages.hpp"
#include "observables.hpp"

#ifndef FRACTAL_VERSION
#define FRACTAL_VERSION "unknown"
#endif

namespace fractal::cli {

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

std::uint64_t peak_rss_bytes() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<std::uint64_t>(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

nlohmann::json to_json(const SimulationCounters& c) {
  return {{"events", c.events},           {"stale_events", c.stale_events},
          {"elastic_collisions", c.elastic_collisions}, {"merges", c.merges},
          {"refreshes", c.refreshes},     {"predictions", c.predictions},
          {"candidate_pairs", c.candidate_pairs}, {"node_pairs", c.node_pairs},
          {"grid_rebuilds", c.grid_rebuilds}, {"parallel_predictions", c.parallel_predictions},
          {"dropped_stale_events", c.dropped_stale_events}, {"near_lists_built", c.near_lists_built},
          {"near_list_pairs", c.near_list_pairs}};
}

// Peak memory per particle, measured (bench/RESULTS.md: under 300 bytes at N = 10^6 for
// nu = 0.0078 and 0.078, about 320 at nu = 0.78) with a margin.
constexpr double kBytesPerParticle = 700.0;

// Refuses, before allocating anything, a run that cannot fit in this machine's memory.
void check_memory(std::size_t particles) {
  const long pages = ::sysconf(_SC_PHYS_PAGES), page = ::sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page <= 0) return;
  const double available = static_cast<double>(pages) * static_cast<double>(page);
  const double needed = kBytesPerParticle * static_cast<double>(particles);
  if (needed > available) {
    char message[200];
    std::snprintf(message, sizeof message,
                  "--particles %zu needs about %.1f GB of memory, more than the %.1f GB this machine has", particles,
                  needed / 1e9, available / 1e9);
    throw InputError(message);
  }
}

double mean_speed(const ParticleState& s) {
  double sum = 0.0;
  for (const Vec2& v : s.velocity) sum += v.norm();
  return s.size() ? sum / static_cast<double>(s.size()) : 0.0;
}

// A file of the run: staged with the others where the run stages them, else written at once.
void write_output(const SimulateOptions& o, const std::string& path, const std::function<void(std::ostream&)>& write) {
  if (o.outputs != nullptr) {
    o.outputs->write(path, write);
  } else {
    write_atomically(path, write);
  }
}

// A snapshot's files, OUT/ and the stem: snapshots/clusters_NNNNNN (named by its number of
// clusters) or snapshots/time_T.
std::string snapshot_stem(Snapshot::Trigger trigger, std::size_t clusters, double requested_time) {
  char name[64];
  if (trigger == Snapshot::Trigger::clusters) {
    std::snprintf(name, sizeof name, "clusters_%06zu", clusters);
  } else {
    std::snprintf(name, sizeof name, "time_%s", format_double(requested_time).c_str());
  }
  return std::string("snapshots/") + name;
}

// Writes one snapshot as OUT/snapshot_stem().{xyz,csv} and records it with the mass-radius
// fit over its clusters.
void write_snapshot(const SimulateOptions& o, SceneRun& r, const Snapshot& s) {
  const auto start = Clock::now();
  ensure_output_directory(o.out + "/snapshots");
  const std::string stem = snapshot_stem(s.trigger, s.clusters, s.requested_time);
  write_output(o, o.out + "/" + stem + ".xyz", [&](std::ostream& out) { write_snapshot_xyz(out, s); });
  write_output(o, o.out + "/" + stem + ".csv", [&](std::ostream& out) { write_snapshot_csv(out, s); });
  nlohmann::ordered_json entry = {{"trigger", s.trigger == Snapshot::Trigger::clusters ? "clusters" : "time"}};
  if (s.trigger == Snapshot::Trigger::clusters) {
    entry["requested_clusters"] = s.requested_clusters;
  } else {
    entry["requested_time"] = s.requested_time;
  }
  entry["time"] = s.time;
  entry["clusters"] = s.clusters;
  entry["xyz"] = stem + ".xyz";
  entry["csv"] = stem + ".csv";
  r.snapshots.push_back(entry);
  // The same item `fractal-ed analyze` writes for this snapshot into analysis.json.
  r.snapshot_mass_radius.push_back(
      {{"csv", entry["csv"]}, {"clusters", entry["clusters"]}, {"time", entry["time"]},
       {"cluster_mass_radius", cluster_mass_radius_json({s.state.position, s.cluster_of, s.state.box_size})}});
  r.snapshot_seconds += seconds_since(start);
}

}  // namespace

namespace {
std::function<void()> checkpoint_hook(const SimulateOptions& o, const SceneRun& r);
}  // namespace

namespace {

SimulationOptions phase_options(const SimulateOptions& o, ProgressLine& progress, const SceneRun& r) {
  SimulationOptions options;
  options.progress = [&progress](const Progress& p) { progress.update(p); };
  options.max_events = o.max_events;
  options.gas_strips = o.gas_strips;
  options.filter_lanes = o.gas_filter_lanes;
  options.validate_every = o.validate_every;
  options.interrupt = o.interrupt;
  options.between_events = checkpoint_hook(o, r);
  return options;
}

// The aggregation's options: phase_options plus the time limit, the merge log and snapshots.
SimulationOptions aggregation_options(const SimulateOptions& o, SceneRun& r, ProgressLine& progress) {
  SimulationOptions options = phase_options(o, progress, r);
  options.log_merges = o.log_merges;
  options.max_time = o.max_time;
  options.snapshot_clusters = o.snapshots_at_clusters;
  options.snapshot_times = o.snapshots_at_times;
  if (!o.snapshots_at_clusters.empty() || !o.snapshots_at_times.empty()) {
    options.snapshot = [&o, &r](const Snapshot& s) { write_snapshot(o, r, s); };
  }
  return options;
}

// Whether a scene has an elastic phase: not with --initial (its velocities are used as given)
// nor with --thermalize-collisions 0.
bool runs_elastic_phase(const SimulateOptions& o) { return o.initial_file.empty() && o.thermalize_collisions > 0; }

// Runs one phase (`run` returns its stop) with r.phase_started set, which a checkpoint taken
// inside it reads, and adds its wall time to `seconds`.
template <class Run>
StopReason timed_phase(SceneRun& r, double& seconds, ProgressLine& progress, Run&& run) {
  r.phase_started = Clock::now();
  const StopReason stop = run();
  progress.finish_phase();
  seconds += seconds_since(r.phase_started);
  r.phase_started = {};
  return stop;
}

// Runs (or continues) the elastic phase in r.gas to its end; the aggregation's initial state
// then replaces r.initial, unless the phase was interrupted (r.gas is kept for a checkpoint).
void thermalize_scene(const SimulateOptions& o, SceneRun& r, ProgressLine& progress) {
  r.thermal_stop =
      timed_phase(r, r.thermalize_seconds, progress, [&] { return r.gas->thermalize(o.thermalize_collisions); });
  r.thermal_counters = r.gas->counters();
  r.thermal_strips = r.gas->strip_runs();
  r.gas_filter_lanes = r.gas->filter_lanes();
  r.thermal_parallel_seconds += r.gas->parallel_seconds();
  if (r.thermal_stop == StopReason::interrupted) return;
  if (r.thermal_stop != StopReason::done) {  // (warnings print with --quiet too)
    std::fprintf(stderr, "fractal-ed: warning: thermalization ended early (%s): not every particle collided %u times\n",
                 to_string(r.thermal_stop), o.thermalize_collisions);
  }
  ParticleState final_state = r.gas->take_state();  // its event list and cells freed first
  r.gas.reset();  // before the reordered copy: one state beside the gas at most
  r.initial = restored(final_state, r.order);
  free_storage(r.order);  // freed, not only emptied: 4 bytes a particle at the peak
}

}  // namespace

SceneRun run_scene(const SimulateOptions& o, ProgressLine& progress,
                   const std::function<void(const ParticleState&)>& on_initial,
                   const std::function<void(std::size_t)>& on_start) {
  SceneRun r;
  // 1. Initial state, 2. thermalization.
  if (!o.initial_file.empty()) {
    std::string warning;
    r.initial = read_initial_csv(o.initial_file, *o.box_size, &warning);
    if (!warning.empty()) std::fprintf(stderr, "fractal-ed: warning: %s\n", escape_control_bytes(warning).c_str());
  } else {
    const double box = o.box_size ? *o.box_size : box_size_for(o.particles, o.packing_fraction.value_or(0.0078));
    check_memory(o.particles);
    r.initial = make_lattice(o.particles, box, o.lattice);
    assign_random_velocities(r.initial, o.seed);
  }
  r.particles = r.initial.size();
  r.box_size = r.initial.box_size;
  if (on_start) on_start(r.particles);
  if (runs_elastic_phase(o)) {
    r.order = spatial_order(r.initial);
    // The gas holds the state from here; one copy at a time (32 bytes a particle each).
    ParticleState start = reordered(r.initial, r.order);
    r.initial = ParticleState{};
    r.gas = std::make_unique<ElasticGas>(std::move(start), phase_options(o, progress, r));
    thermalize_scene(o, r, progress);
    if (r.thermal_stop == StopReason::interrupted) return r;
  }
  aggregate_scene(o, r, progress, on_initial);
  return r;
}

void aggregate_scene(const SimulateOptions& o, SceneRun& r, ProgressLine& progress,
                     const std::function<void(const ParticleState&)>& on_initial) {
  auto report = [&progress](const Progress& p) { progress.update(p); };
  r.mean_speed_initial = mean_speed(r.initial);
  if (on_initial) on_initial(r.initial);

  // 3. Aggregation (its time from the engine's construction, its initial prediction).
  r.stop = timed_phase(r, r.aggregate_seconds, progress, [&] {
    SimulationOptions options = aggregation_options(o, r, progress);
    options.progress = report;
    // Written out already: the engine takes the state and frees it before its first prediction.
    r.sim = std::make_unique<Simulation>(std::move(r.initial), CollisionRule::sticking, options);
    r.initial = ParticleState{};
    return r.sim->aggregate();
  });
  warn_if_unfinished(r);
}

void warn_if_unfinished(const SceneRun& r) {
  if (r.stop != StopReason::done && r.stop != StopReason::interrupted) {
    std::fprintf(stderr, "fractal-ed: warning: aggregation ended with %zu clusters left (%s)\n", r.sim->cluster_count(),
                 to_string(r.stop));
  }
}

namespace {

// The run's parameters and thermalization record, as a checkpoint carries them. Its times
// cover the run so far, a phase still running included (a periodic checkpoint).
nlohmann::json context_of(const SimulateOptions& o, const SceneRun& r) {
  const bool running = r.phase_started != Clock::time_point{};
  const double in_phase = running ? seconds_since(r.phase_started) : 0.0;
  const bool aggregating = r.sim != nullptr;
  nlohmann::json c = {{"particles", r.particles},
                      {"box_size", r.box_size},
                      {"seed", o.seed},
                      {"lattice", to_string(o.lattice)},
                      {"thermalize_collisions", o.thermalize_collisions},
                      {"initial_file", o.initial_file},
                      {"out", o.out},
                      // The folder wherever a resume runs (a relative --out read from here).
                      {"out_absolute", std::filesystem::absolute(o.out).lexically_normal().string()},
                      {"log_merges", o.log_merges},
                      {"mean_speed_initial", r.mean_speed_initial},
                      {"thermalize_stop", static_cast<int>(r.thermal_stop)},
                      {"thermalize_seconds", r.thermalize_seconds + (aggregating ? 0.0 : in_phase)},
                      {"thermal_parallel_seconds",
                       r.thermal_parallel_seconds + (running && !aggregating && r.gas ? r.gas->parallel_seconds() : 0.0)},
                      {"aggregate_seconds", r.aggregate_seconds + (aggregating ? in_phase : 0.0)},
                      {"aggregate_parallel_seconds",
                       r.aggregate_parallel_seconds + (aggregating ? r.sim->parallel_seconds() : 0.0)},
                      {"total_seconds", r.earlier_seconds + seconds_since(r.started)},
                      {"phase", r.sim ? "aggregate" : "thermalize"},
                      {"snapshots_at_clusters", o.snapshots_at_clusters},
                      {"snapshots_at_times", o.snapshots_at_times},
                      {"snapshots", r.snapshots},
                      {"snapshot_mass_radius", r.snapshot_mass_radius},
                      {"snapshot_seconds", r.snapshot_seconds}};
  c["thermal_counters"] = to_json(r.thermal_counters);
  return c;
}

// A checkpoint is staged with the files staged so far (initial.csv, the snapshots taken),
// and they go into place together, since a resume from it writes only what comes after: at
// once, or (commit_now = false, the one a run writes as it stops) with the run's outputs.
// A checkpoint that cannot be written puts nothing in place.
void save_checkpoint(const SimulateOptions& o, const SceneRun& r, bool commit_now = true) {
  // The state straight into the file: a copy of it in memory beside the engine would
  // double the run's memory (write_checkpoint()).
  if (r.sim) {
    write_checkpoint(o.checkpoint, context_of(o, r).dump(), [&](ArchiveWriter& out) { r.sim->save(out); }, "", o.outputs);
  } else if (r.gas) {
    const std::string_view order(reinterpret_cast<const char*>(r.order.data()), r.order.size() * sizeof(std::uint32_t));
    write_checkpoint(o.checkpoint, context_of(o, r).dump(), [&](ArchiveWriter& out) { r.gas->save(out); }, order,
                     o.outputs);
  }
  if (commit_now && o.outputs != nullptr) o.outputs->commit();
}

// Periodic checkpoints from inside the event loop, at most every checkpoint_every seconds.
std::function<void()> checkpoint_hook(const SimulateOptions& o, const SceneRun& r) {
  if (o.checkpoint.empty()) return {};
  auto last = std::make_shared<Clock::time_point>(Clock::now());
  // One that cannot be written (a full disk) is a warning, and the run goes on: its outputs
  // do not need it, and the next one may succeed.
  return [&o, &r, last] {
    if (seconds_since(*last) < o.checkpoint_every) return;
    try {
      save_checkpoint(o, r);
    } catch (const InputError& e) {
      std::fprintf(stderr, "fractal-ed: warning: %s; the run goes on without this checkpoint\n",
                   escape_control_bytes(e.what()).c_str());
    }
    *last = Clock::now();
  };
}

}  // namespace

// 4. Outputs of a run that reached the end of aggregation or stopped early.
void write_outputs(const SimulateOptions& o, SceneRun& r, double total_seconds) {
  const std::string dir = o.out + "/";
  // A checkpoint, if any, is written: the final state and the observables take the memory
  // of the event queue and the broad phase instead of adding to the peak.
  r.sim->release_predictions();
  const Simulation& sim = *r.sim;
  const ParticleState final_state = sim.state();
  const std::vector<std::uint32_t> cluster_of = sim.cluster_ids();
  write_output(o, dir + "final.csv", [&](std::ostream& out) { write_final_csv(out, final_state, cluster_of); });
  write_output(o, dir + "timeseries.csv", [&](std::ostream& out) { write_time_series_csv(out, sim.time_series()); });
  if (o.log_merges) {
    write_output(o, dir + "merges.csv", [&](std::ostream& out) { write_merges_csv(out, sim.merges()); });
  }
  const SimulationCounters c = sim.counters();
  const SimulationCounters& t = r.thermal_counters;
  if (sim.snapshots_left() != 0) {
    std::fprintf(stderr, "fractal-ed: warning: %zu requested snapshot%s not reached: the run ended at time %.6g with %zu "
                 "cluster%s (%s)\n", sim.snapshots_left(), sim.snapshots_left() == 1 ? " was" : "s were", sim.time(),
                 sim.cluster_count(), sim.cluster_count() == 1 ? "" : "s", to_string(r.stop));
  }

  // What `fractal-ed analyze OUTDIR` computes from these files, from the state in memory.
  const auto observables_start = Clock::now();
  std::vector<double> series_time, series_mean, series_energy;
  std::vector<std::uint32_t> series_clusters;
  for (const TimeSample& s : sim.time_series()) {
    series_time.push_back(s.time);
    series_clusters.push_back(s.clusters);
    series_mean.push_back(s.mean_cluster_size);
    series_energy.push_back(s.kinetic_energy_per_particle);
  }
  const std::string hash = sim.state_hash();
  const double final_time = sim.time();
  const std::size_t clusters = sim.cluster_count();
  const double parallel_seconds = r.thermal_parallel_seconds + r.aggregate_parallel_seconds + sim.parallel_seconds();
  // The engine is done with: free it before measuring, so that the observables reuse its
  // memory instead of adding to the peak (`sim` is not used below this line).
  r.sim.reset();
  const Observables measured = measure_observables({final_state.position, cluster_of, r.box_size},
                                                   {series_time, series_clusters, series_mean, series_energy},
                                                   kDefaultCentres, kDefaultCentreSeed);
  nlohmann::ordered_json observables = {
      {"computed_by",
       "fractal-ed simulate from the final state and the time series, with the defaults of fractal-ed analyze "
       "(--centres 10 --seed 1); `fractal-ed analyze OUTDIR` recomputes the same numbers from the files and also "
       "writes the N(r) table mass_radius.csv and every cluster's size and Rg, clusters.csv, which are not repeated "
       "here"}};
  for (const auto& item : measured.json.items()) observables[item.key()] = item.value();
  observables["snapshots"] = r.snapshot_mass_radius;
  const double observables_seconds = seconds_since(observables_start);

  const std::uint64_t rss = peak_rss_bytes();
  const double nu = packing_fraction(r.particles, r.box_size);
  nlohmann::ordered_json summary = {
      {"version", FRACTAL_VERSION},
      {"particles", r.particles},
      {"box_size", r.box_size},
      {"packing_fraction", nu},
      {"seed", o.initial_file.empty() ? nlohmann::ordered_json(o.seed) : nlohmann::ordered_json()},  // null: velocities from the file
      {"threads", o.threads},
      {"lattice", o.initial_file.empty() ? to_string(o.lattice) : "file"},
      {"initial_file", o.initial_file},
      {"thermalize_collisions", o.initial_file.empty() ? o.thermalize_collisions : 0},
      {"thermalize_stop", runs_elastic_phase(o) ? to_string(r.thermal_stop) : "skipped"},
      {"mean_speed_initial", r.mean_speed_initial},
      {"final_time", final_time},
      {"clusters", clusters},
      {"stop", to_string(r.stop)},
      {"resumed", r.resumed},
      {"merges", c.merges},
      {"elastic_collisions", t.elastic_collisions},
      {"events", t.events + c.events},
      {"counters", {{"thermalize", to_json(t)}, {"aggregate", to_json(c)}}},
      {"gas_strips",
       {{"strips", r.thermal_strips.strips},
        {"rounds", r.thermal_strips.rounds},
        {"undone_rounds", r.thermal_strips.undone_rounds},
        {"round_events", r.thermal_strips.round_events},
        {"undone_events", r.thermal_strips.undone_events}}},
      {"gas_filter_lanes", r.gas_filter_lanes},
      {"wall_seconds", {{"thermalize", r.thermalize_seconds}, {"aggregate", r.aggregate_seconds}, {"total", total_seconds},
                        {"parallel_prediction", parallel_seconds},
                        {"snapshots", r.snapshot_seconds}, {"observables", observables_seconds}}},
      {"peak_rss_bytes", rss},
      {"huge_pages", huge_pages_requested()},
      {"bytes_per_particle", static_cast<double>(rss) / static_cast<double>(r.particles)},
      {"state_hash", hash},
      {"snapshots", r.snapshots},
      {"observables", observables},
  };
  write_output(o, dir + "summary.json", [&](std::ostream& out) { out << summary.dump(2) << '\n'; });

  // (summary.json still has the numbers of a cluster too small for them, flagged too_small.)
  char dimension_buffer[64];
  if (fractal_dimension_reportable(measured)) {
    std::snprintf(dimension_buffer, sizeof dimension_buffer, "d_f = %.3f ± %.3f", measured.fractal.all.dimension,
                  measured.fractal.all.error);
  } else {
    std::snprintf(dimension_buffer, sizeof dimension_buffer, "%s", kTooSmallForFractalDimension);
  }
  const std::string dimension_text = dimension_buffer;
  const std::string start_text =
      o.initial_file.empty() ? std::string(to_string(o.lattice)) + " start, seed " + std::to_string(o.seed) : "file start";
  std::printf(
      "fractal-ed %s: %zu particle%s in a box of side %.6g (packing fraction %.4g, %s). "
      "Thermalization: %llu elastic collisions in %.2f s. Aggregation: %llu merge%s to %zu cluster%s at time %.6g "
      "in %.2f s (%llu events, %llu stale). Largest cluster: %zu particle%s, %s. Peak memory %.1f MB; "
      "state hash %s; outputs in %s\n",
      FRACTAL_VERSION, r.particles, r.particles == 1 ? "" : "s", r.box_size, nu, start_text.c_str(),
      static_cast<unsigned long long>(t.elastic_collisions),
      r.thermalize_seconds, static_cast<unsigned long long>(c.merges), c.merges == 1 ? "" : "s", clusters,
      clusters == 1 ? "" : "s", final_time, r.aggregate_seconds, static_cast<unsigned long long>(c.events),
      static_cast<unsigned long long>(c.stale_events), measured.largest.size(), measured.largest.size() == 1 ? "" : "s",
      dimension_text.c_str(),
      static_cast<double>(rss) / 1e6, hash.c_str(), o.out.c_str());
}

namespace {

// The files with fixed names that a run writes into --out.
std::vector<std::string> fixed_output_paths(const SimulateOptions& o) {
  std::vector<std::string> paths;
  for (const char* name : {"initial.csv", "final.csv", "timeseries.csv", "summary.json"}) paths.push_back(o.out + "/" + name);
  if (o.log_merges) paths.push_back(o.out + "/merges.csv");
  return paths;
}

// A run killed before its outputs went into place leaves them as NAME.tmp.PID (StagedFiles):
// said once, so that a later run into the same folder does not leave them unexplained. They
// are the user's to rename or remove; no run touches them.
void warn_of_leftover_temporaries(const std::string& out) {
  std::vector<std::string> left = leftover_temporaries(out);
  const std::vector<std::string> below = leftover_temporaries(out + "/snapshots");
  left.insert(left.end(), below.begin(), below.end());
  if (left.empty()) return;
  std::fprintf(stderr,
               "fractal-ed: warning: %s holds %zu file%s that a killed run wrote but never put in place (such as %s); "
               "this run leaves %s as %s\n",
               escape_control_bytes(out).c_str(), left.size(), left.size() == 1 ? "" : "s",
               escape_control_bytes(left.front()).c_str(), left.size() == 1 ? "it" : "them",
               left.size() == 1 ? "it is" : "they are");
}

// Every path a run writes, checked before it starts: one that cannot take a file (a missing
// directory, a directory in a file's place) would otherwise stop the run at its end.
// --out is made first, so that a checkpoint may lie in it (a refused run removes the folder
// it made again: with_output_folder()). (A resume rewrites its checkpoint only if it stops
// early, so it is not refused for one it cannot rewrite: its caller passes check_checkpoint =
// false.) The snapshots' files wait for the number of particles:
// check_snapshots_and_checkpoint().
void check_outputs(const SimulateOptions& o, bool check_checkpoint) {
  if (!o.snapshots_at_clusters.empty() || !o.snapshots_at_times.empty()) check_directory_path(o.out + "/snapshots");
  ensure_output_directory(o.out);
  warn_of_leftover_temporaries(o.out);
  if (check_checkpoint && !o.checkpoint.empty()) check_writable("--checkpoint", o.checkpoint);
  for (const std::string& path : fixed_output_paths(o)) check_writable("--out", path);
}

// Whether two paths name the same file (one need not exist yet).
bool same_file(const std::string& a, const std::string& b) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec) && !ec;
}

// The snapshots' files, by the names a run of N particles gives them (a cluster count
// passes every value from N down: a value v >= N is taken at the start, as clusters_N),
// checked as check_outputs() checks the others; and the checkpoint, which must be none of
// the run's files nor its --initial (it would overwrite the one or be overwritten).
void check_snapshots_and_checkpoint(const SimulateOptions& o, std::size_t particles) {
  std::vector<std::string> snapshots;
  for (const std::uint32_t v : o.snapshots_at_clusters) {
    const std::string stem = snapshot_stem(Snapshot::Trigger::clusters, std::min<std::size_t>(v, particles), 0.0);
    for (const char* ext : {".xyz", ".csv"}) snapshots.push_back(o.out + "/" + stem + ext);
  }
  for (const double t : o.snapshots_at_times) {
    const std::string stem = snapshot_stem(Snapshot::Trigger::time, 0, t);
    for (const char* ext : {".xyz", ".csv"}) snapshots.push_back(o.out + "/" + stem + ext);
  }
  std::error_code ec;
  if (std::filesystem::is_directory(o.out + "/snapshots", ec)) {
    for (const std::string& path : snapshots) check_writable("--out", path);
  }
  if (o.checkpoint.empty()) return;
  std::vector<std::string> paths = fixed_output_paths(o);
  paths.insert(paths.end(), snapshots.begin(), snapshots.end());
  if (!snapshots.empty()) paths.push_back(o.out + "/snapshots");
  for (const std::string& path : paths) {
    if (same_file(o.checkpoint, path)) throw InputError("--checkpoint " + o.checkpoint + ": is the run's output " + path);
  }
  if (!o.initial_file.empty() && same_file(o.checkpoint, o.initial_file))
    throw InputError("--checkpoint " + o.checkpoint + ": is the --initial file");
}

// The end of a run that reached aggregation: its checkpoint if it stopped early, then its
// outputs, all staged and put in place together (a run killed or failing before then leaves
// the folder and the checkpoint as they were). A checkpoint that cannot be written does not
// cost the outputs (they do not need it): it is reported once they are in place.
int finish_run(const SimulateOptions& o, SceneRun& r, double seconds) {
  std::string checkpoint_error;
  if (!o.checkpoint.empty() && r.stop != StopReason::done) {
    try {
      save_checkpoint(o, r, false);
    } catch (const InputError& e) {
      checkpoint_error = e.what();
    }
  }
  write_outputs(o, r, r.earlier_seconds + seconds);  // (a resumed run: its earlier processes' too)
  o.outputs->commit();
  if (!checkpoint_error.empty()) {
    throw InputError(checkpoint_error + (r.stop == StopReason::interrupted ? " (the run was interrupted; its outputs are written)"
                                                                           : " (the outputs are written)"));
  }
  return r.stop == StopReason::interrupted ? kInterruptedWithOutputs : 0;
}

// Runs `run` (a simulate or a resume), which stages its files in `staged`. A run that fails,
// or is interrupted before it has anything to write, leaves no file of its own: its staged
// files are dropped, and the folders it made (--out, any above it, snapshots/) removed again
// where they are empty.
int with_output_folder(const std::string& out, StagedFiles& staged, const std::function<int()>& run) {
  namespace fs = std::filesystem;
  std::error_code ec;
  // The folders create_directories() will make, deepest first: each literal component (not
  // "." or "..", which name folders made or found under another name) that is missing, unless
  // it names an existing folder once its ".." are resolved (new/../keep: keep is not made).
  std::vector<fs::path> made;
  for (fs::path p = fs::path(out) / "snapshots"; !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    const bool resolves_to_existing = fs::exists(fs::absolute(p, ec).lexically_normal(), ec);
    if (p.filename() != "." && p.filename() != ".." && !p.filename().empty() && !resolves_to_existing) made.push_back(p);
    if (p == p.parent_path()) break;
  }
  const auto remove_made = [&] {
    for (const fs::path& p : made) {
      if (fs::is_directory(p, ec) && fs::is_empty(p, ec)) fs::remove(p, ec);
    }
  };
  try {
    const int status = run();
    if (status == kInterruptedBeforeOutputs) remove_made();
    return status;
  } catch (...) {
    staged.discard();
    remove_made();
    throw;
  }
}

}  // namespace

int run_simulate(const SimulateOptions& given) {
  SimulateOptions o = given;
  StagedFiles staged;
  o.outputs = &staged;
  return with_output_folder(o.out, staged, [&] {
    const auto start = Clock::now();
    check_outputs(o, true);
    const std::string dir = o.out + "/";
    ProgressLine progress(!o.quiet);
    SceneRun r = run_scene(
        o, progress,
        [&](const ParticleState& initial) {
          write_output(o, dir + "initial.csv", [&](std::ostream& out) { write_particles_csv(out, initial); });
        },
        [&](std::size_t particles) { check_snapshots_and_checkpoint(o, particles); });
    if (!r.sim) {  // interrupted while thermalizing: only the checkpoint (if asked for) to write
      if (!o.checkpoint.empty()) save_checkpoint(o, r);
      return kInterruptedBeforeOutputs;
    }
    return finish_run(o, r, seconds_since(start));
  });
}

namespace {

// A resume into another folder than the run's own (`own`) from a checkpoint taken during the
// aggregation: the files the run wrote before it, which the resume will not write again
// (initial.csv, the snapshots taken), copied over with its outputs, so that the new folder is
// whole (analyze reads every snapshot summary.json lists). One missing is a warning.
void copy_earlier_files(const std::string& own, const SimulateOptions& o, const SceneRun& r) {
  std::vector<std::string> names = {"initial.csv"};
  for (const auto& entry : r.snapshots) {
    for (const char* key : {"xyz", "csv"}) {
      if (entry.contains(key) && entry[key].is_string()) names.push_back(entry[key].get<std::string>());
    }
  }
  for (const std::string& name : names) {
    const std::string from = own + "/" + name;
    std::ifstream in(from, std::ios::binary);
    std::error_code ec;
    if (!in || std::filesystem::is_directory(from, ec)) {
      std::fprintf(stderr, "fractal-ed: warning: %s not found: the resumed run's folder %s lacks it\n",
                   escape_control_bytes(from).c_str(), escape_control_bytes(o.out).c_str());
      continue;
    }
    const std::string to = o.out + "/" + name;
    if (name.starts_with("snapshots/")) ensure_output_directory(o.out + "/snapshots");
    write_output(o, to, [&](std::ostream& out) {
      if (in.peek() != std::char_traits<char>::eof()) out << in.rdbuf();  // (an empty one: nothing to insert)
    });
  }
}

// A resume from its checkpoint's parsed context on: the checks of its outputs, then the run
// (`own`: the run's own output folder, which o.out may differ from).
int resume_run(const std::string& path, const Checkpoint& checkpoint, const std::string& phase, SimulateOptions& o,
               SceneRun& r, Clock::time_point start, const std::string& own) {
  check_outputs(o, false);
  check_snapshots_and_checkpoint(o, r.particles);
  if (phase == "aggregate" && !same_file(own, o.out)) copy_earlier_files(own, o, r);
  ProgressLine progress(!o.quiet);
  r.resumed = true;
  if (phase == "thermalize") {
    if (checkpoint.extra.size() != r.particles * sizeof(std::uint32_t))
      throw InputError(path + ": checkpoint context and state disagree");
    r.order.resize(r.particles);
    std::memcpy(r.order.data(), checkpoint.extra.data(), checkpoint.extra.size());
    for (const std::uint32_t p : r.order) {
      if (p >= r.particles) throw InputError(path + ": malformed checkpoint order");
    }
    try {
      load_checkpoint_state(path, checkpoint,
                            [&](ArchiveReader& in) { r.gas = ElasticGas::load(in, phase_options(o, progress, r)); });
    } catch (const ArchiveError& e) {
      throw InputError(path + ": malformed checkpoint state: " + e.what());
    }
    if (r.gas->particle_count() != r.particles) throw InputError(path + ": checkpoint context and state disagree");
    thermalize_scene(o, r, progress);
    if (r.thermal_stop == StopReason::interrupted) {
      save_checkpoint(o, r);
      return kInterruptedBeforeOutputs;
    }
    const std::string dir = o.out + "/";
    aggregate_scene(o, r, progress, [&](const ParticleState& initial) {
      write_output(o, dir + "initial.csv", [&](std::ostream& out) { write_particles_csv(out, initial); });
    });
    return finish_run(o, r, seconds_since(start));
  }
  try {
    load_checkpoint_state(path, checkpoint,
                          [&](ArchiveReader& in) { r.sim = Simulation::load(in, aggregation_options(o, r, progress)); });
  } catch (const ArchiveError& e) {
    throw InputError(path + ": malformed checkpoint state: " + e.what());
  }
  if (r.sim->particle_count() != r.particles) throw InputError(path + ": checkpoint context and state disagree");
  if (r.sim->time() > o.max_time) {
    std::fprintf(stderr, "fractal-ed: warning: the checkpoint is at time %.6g, past --max-time %.6g: nothing is run, "
                 "the outputs show the checkpoint's state\n", r.sim->time(), o.max_time);
  }
  r.stop = timed_phase(r, r.aggregate_seconds, progress, [&] { return r.sim->aggregate(); });
  warn_if_unfinished(r);
  return finish_run(o, r, seconds_since(start));
}

}  // namespace

int run_resume(const std::string& path, const ResumeOverrides& overrides) {
  const auto start = Clock::now();
  // The state stays in the file until the engine loads it from there (resume_run()).
  const Checkpoint checkpoint = read_checkpoint(path, false);
  SimulateOptions o;
  SceneRun r;
  r.started = start;
  std::string phase;
  std::string c_out_absolute;  // the context's out_absolute, if it has one
  try {
    const nlohmann::json c = nlohmann::json::parse(checkpoint.context);
    r.particles = c.at("particles").get<std::size_t>();
    r.box_size = c.at("box_size").get<double>();
    o.seed = c.at("seed").get<std::uint64_t>();
    o.lattice = c.at("lattice").get<std::string>() == "hexagonal" ? Lattice::hexagonal : Lattice::square;
    o.thermalize_collisions = c.at("thermalize_collisions").get<std::uint32_t>();
    o.initial_file = c.at("initial_file").get<std::string>();
    o.out = c.at("out").get<std::string>();
    c_out_absolute = c.value("out_absolute", std::string());
    o.log_merges = c.at("log_merges").get<bool>();
    r.mean_speed_initial = c.at("mean_speed_initial").get<double>();
    r.thermal_stop = static_cast<StopReason>(c.at("thermalize_stop").get<int>());
    r.thermalize_seconds = c.at("thermalize_seconds").get<double>();
    r.thermal_parallel_seconds = c.at("thermal_parallel_seconds").get<double>();
    r.aggregate_seconds = c.at("aggregate_seconds").get<double>();
    // (Absent from the contexts of earlier builds: their states, where this build reads them,
    // lose only the earlier processes' total and their aggregation's parallel time.)
    r.aggregate_parallel_seconds = c.value("aggregate_parallel_seconds", 0.0);
    r.earlier_seconds = c.value("total_seconds", r.thermalize_seconds + r.aggregate_seconds);
    phase = c.at("phase").get<std::string>();
    o.snapshots_at_clusters = c.at("snapshots_at_clusters").get<std::vector<std::uint32_t>>();
    o.snapshots_at_times = c.at("snapshots_at_times").get<std::vector<double>>();
    r.snapshots = c.at("snapshots");
    r.snapshot_mass_radius = c.at("snapshot_mass_radius");
    r.snapshot_seconds = c.at("snapshot_seconds").get<double>();
    if (phase != "thermalize" && phase != "aggregate") throw InputError(path + ": unknown phase " + phase);
    const nlohmann::json& t = c.at("thermal_counters");
    SimulationCounters& tc = r.thermal_counters;
    for (auto [name, field] : {std::pair{"events", &tc.events}, {"stale_events", &tc.stale_events},
                               {"elastic_collisions", &tc.elastic_collisions}, {"merges", &tc.merges},
                               {"refreshes", &tc.refreshes}, {"predictions", &tc.predictions},
                               {"candidate_pairs", &tc.candidate_pairs}, {"node_pairs", &tc.node_pairs},
                               {"grid_rebuilds", &tc.grid_rebuilds}, {"parallel_predictions", &tc.parallel_predictions},
                               {"dropped_stale_events", &tc.dropped_stale_events}}) {
      *field = t.at(name).get<std::uint64_t>();
    }
    // Absent from earlier checkpoints, whose states this build then refuses by their format.
    tc.near_lists_built = t.value("near_lists_built", std::uint64_t{0});
    tc.near_list_pairs = t.value("near_list_pairs", std::uint64_t{0});
  } catch (const nlohmann::json::exception& e) {
    throw InputError(path + ": malformed checkpoint context: " + e.what());
  }
  // The run's own folder: where simulate made it (checkpoints before out_absolute: --out as
  // given, read from the folder resume runs in).
  const std::string own = c_out_absolute.empty() ? o.out : c_out_absolute;
  o.out = overrides.out.empty() ? own : overrides.out;
  o.threads = overrides.threads;
  o.gas_strips = overrides.gas_strips;
  o.gas_filter_lanes = overrides.gas_filter_lanes;
  o.quiet = overrides.quiet;
  o.max_time = overrides.max_time;
  o.max_events = overrides.max_events;
  o.validate_every = overrides.validate_every;
  o.interrupt = overrides.interrupt;
  o.checkpoint = path;
  o.checkpoint_every = overrides.checkpoint_every;
  StagedFiles staged;
  o.outputs = &staged;
  return with_output_folder(o.out, staged, [&] { return resume_run(path, checkpoint, phase, o, r, start, own); });
}

}  // namespace fractal::cli
