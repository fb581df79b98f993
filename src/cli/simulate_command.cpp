// simulate: initial state -> thermalization (elastic) -> aggregation (sticking) -> outputs.
#include "simulate_command.hpp"

#include <sys/resource.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <nlohmann/json.hpp>

#include "fractal/output_files.hpp"
#include "fractal/simulation.hpp"
#include "fractal/spatial_order.hpp"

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
          {"grid_rebuilds", c.grid_rebuilds}, {"parallel_predictions", c.parallel_predictions}};
}

double mean_speed(const ParticleState& s) {
  double sum = 0.0;
  for (const Vec2& v : s.velocity) sum += v.norm();
  return s.size() ? sum / static_cast<double>(s.size()) : 0.0;
}

}  // namespace

SceneRun run_scene(const SimulateOptions& o, ProgressLine& progress,
                   const std::function<void(const ParticleState&)>& on_initial) {
  SceneRun r;
  auto report = [&progress](const Progress& p) { progress.update(p); };
  // 1. Initial state, 2. thermalization.
  if (!o.initial_file.empty()) {
    r.initial = read_initial_csv(o.initial_file, *o.box_size);
  } else {
    const double box = o.box_size ? *o.box_size : box_size_for(o.particles, o.packing_fraction.value_or(0.0078));
    r.initial = make_lattice(o.particles, box, o.lattice);
    assign_random_velocities(r.initial, o.seed);
    if (o.thermalize_collisions > 0) {
      const auto t0 = Clock::now();
      SimulationOptions options;
      options.progress = report;
      options.max_events = o.max_events;
      options.validate_every = o.validate_every;
      options.interrupt = o.interrupt;
      const std::vector<std::uint32_t> order = spatial_order(r.initial);
      Simulation gas(reordered(r.initial, order), CollisionRule::elastic, options);
      r.thermal_stop = gas.thermalize(o.thermalize_collisions);
      progress.finish_phase();
      if (r.thermal_stop != StopReason::done && r.thermal_stop != StopReason::interrupted && !o.quiet) {
        std::fprintf(stderr, "fractal-ed: warning: thermalization ended early (%s): not every particle collided %u times\n",
                     to_string(r.thermal_stop), o.thermalize_collisions);
      }
      r.initial = restored(gas.state(), order);
      r.thermal_counters = gas.counters();
      r.thermal_parallel_seconds = gas.parallel_seconds();
      r.thermalize_seconds = seconds_since(t0);
    }
  }
  if (r.thermal_stop == StopReason::interrupted) return r;
  if (on_initial) on_initial(r.initial);

  // 3. Aggregation.
  const auto t1 = Clock::now();
  SimulationOptions options;
  options.log_merges = o.log_merges;
  options.progress = report;
  options.max_time = o.max_time;
  options.max_events = o.max_events;
  options.validate_every = o.validate_every;
  options.interrupt = o.interrupt;
  r.sim = std::make_unique<Simulation>(r.initial, CollisionRule::sticking, options);
  r.stop = r.sim->aggregate();
  progress.finish_phase();
  r.aggregate_seconds = seconds_since(t1);
  if (r.stop != StopReason::done && r.stop != StopReason::interrupted && !o.quiet) {
    std::fprintf(stderr, "fractal-ed: warning: aggregation ended with %zu clusters left (%s)\n", r.sim->cluster_count(),
                 to_string(r.stop));
  }
  return r;
}

int run_simulate(const SimulateOptions& o) {
  const auto start = Clock::now();
  ensure_output_directory(o.out);
  const std::string dir = o.out + "/";
  ProgressLine progress(!o.quiet);
  SceneRun r = run_scene(o, progress, [&](const ParticleState& initial) {
    write_atomically(dir + "initial.csv", [&](std::ostream& out) { write_particles_csv(out, initial); });
  });
  if (!r.sim) return 1;  // interrupted while thermalizing: nothing of the aggregation to write
  const ParticleState& initial = r.initial;
  const Simulation& sim = *r.sim;
  const StopReason stop = r.stop;
  const auto& thermal_counters = r.thermal_counters;
  const double thermalize_seconds = r.thermalize_seconds, aggregate_seconds = r.aggregate_seconds;
  const double thermal_parallel_seconds = r.thermal_parallel_seconds;
  const StopReason thermal_stop = r.thermal_stop;

  // 4. Outputs.
  const ParticleState final_state = sim.state();
  const std::vector<std::uint32_t> cluster_of = sim.cluster_ids();
  write_atomically(dir + "final.csv", [&](std::ostream& out) { write_final_csv(out, final_state, cluster_of); });
  write_atomically(dir + "timeseries.csv", [&](std::ostream& out) { write_time_series_csv(out, sim.time_series()); });
  if (o.log_merges) {
    write_atomically(dir + "merges.csv", [&](std::ostream& out) { write_merges_csv(out, sim.merges()); });
  }
  const SimulationCounters& c = sim.counters();
  const std::string hash = sim.state_hash();
  const double total_seconds = seconds_since(start);
  const std::uint64_t rss = peak_rss_bytes();
  nlohmann::ordered_json summary = {
      {"version", FRACTAL_VERSION},
      {"particles", initial.size()},
      {"box_size", initial.box_size},
      {"packing_fraction", packing_fraction(initial.size(), initial.box_size)},
      {"seed", o.seed},
      {"threads", o.threads},
      {"lattice", o.initial_file.empty() ? to_string(o.lattice) : "file"},
      {"initial_file", o.initial_file},
      {"thermalize_collisions", o.initial_file.empty() ? o.thermalize_collisions : 0},
      {"thermalize_stop", to_string(thermal_stop)},
      {"mean_speed_initial", mean_speed(initial)},
      {"final_time", sim.time()},
      {"clusters", sim.cluster_count()},
      {"stop", to_string(stop)},
      {"merges", c.merges},
      {"elastic_collisions", thermal_counters.elastic_collisions},
      {"events", thermal_counters.events + c.events},
      {"counters", {{"thermalize", to_json(thermal_counters)}, {"aggregate", to_json(c)}}},
      {"wall_seconds", {{"thermalize", thermalize_seconds}, {"aggregate", aggregate_seconds}, {"total", total_seconds},
                        {"parallel_prediction", thermal_parallel_seconds + sim.parallel_seconds()}}},
      {"peak_rss_bytes", rss},
      {"bytes_per_particle", static_cast<double>(rss) / static_cast<double>(initial.size())},
      {"state_hash", hash},
  };
  write_atomically(dir + "summary.json", [&](std::ostream& out) { out << summary.dump(2) << '\n'; });

  std::printf(
      "fractal-ed %s: %zu particles in a box of side %.6g (packing fraction %.4g, %s start, seed %llu). "
      "Thermalization: %llu elastic collisions in %.2f s. Aggregation: %llu merges to %zu cluster%s at time %.6g "
      "in %.2f s (%llu events, %llu stale). Peak memory %.1f MB; state hash %s; outputs in %s\n",
      FRACTAL_VERSION, initial.size(), initial.box_size, packing_fraction(initial.size(), initial.box_size),
      o.initial_file.empty() ? to_string(o.lattice) : "file", static_cast<unsigned long long>(o.seed),
      static_cast<unsigned long long>(thermal_counters.elastic_collisions), thermalize_seconds,
      static_cast<unsigned long long>(c.merges), sim.cluster_count(), sim.cluster_count() == 1 ? "" : "s", sim.time(),
      aggregate_seconds, static_cast<unsigned long long>(c.events), static_cast<unsigned long long>(c.stale_events),
      static_cast<double>(rss) / 1e6, hash.c_str(), o.out.c_str());
  return 0;
}

}  // namespace fractal::cli
