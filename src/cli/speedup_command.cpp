// speedup: runs the scene once per thread count and round (each in a fresh
// tbb::global_control), fails with status 1 if any state hash differs from the first, and
// reports per-phase wall times of each thread count's fastest run.
#include "speedup_command.hpp"

#include <spawn.h>
#include <sys/wait.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "fractal/initial_state.hpp"
#include "fractal/output_files.hpp"

#ifndef FRACTAL_SOURCE_DIR
#define FRACTAL_SOURCE_DIR "."
#endif

namespace fractal::cli {

namespace {

struct Row {
  int threads;
  double thermalize, aggregate, total, parallel;
  std::string hash;
};

// tools/plot-speedup: in the source tree this binary was built from, else in the tree the
// binary lies in now (BUILD/fractal-ed two levels below the root, as the presets put it: a
// moved or copied tree), else beside the binary. The first of them, when none exists.
std::string plot_script() {
  std::vector<std::string> places = {std::string(FRACTAL_SOURCE_DIR) + "/tools/plot-speedup"};
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    places.push_back((self.parent_path() / "../../tools/plot-speedup").lexically_normal().string());
    places.push_back((self.parent_path() / "plot-speedup").string());
  }
  for (const std::string& p : places) {
    if (::access(p.c_str(), X_OK) == 0) return p;
  }
  return places.front();
}

// Runs tools/plot-speedup CSV PNG (its arguments passed as they are, through no shell);
// returns "" or why it failed: the last line the script printed on stderr, or its status.
std::string draw_plot(const std::string& csv, const std::string& png) {
  const std::string script = plot_script();
  int pipe_ends[2];
  if (::pipe(pipe_ends) != 0) return "cannot make a pipe";
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, pipe_ends[1], STDERR_FILENO);
  posix_spawn_file_actions_addclose(&actions, pipe_ends[0]);
  posix_spawn_file_actions_addclose(&actions, pipe_ends[1]);
  std::string a0 = script, a1 = csv, a2 = png;
  char* argv[] = {a0.data(), a1.data(), a2.data(), nullptr};
  pid_t child = 0;
  const int spawned = posix_spawn(&child, script.c_str(), &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(pipe_ends[1]);
  std::string said;
  char buffer[4096];
  for (ssize_t got; (got = ::read(pipe_ends[0], buffer, sizeof buffer)) > 0;) said.append(buffer, static_cast<std::size_t>(got));
  ::close(pipe_ends[0]);
  if (spawned != 0) return std::string("cannot run ") + script + ": " + std::strerror(spawned);
  int status = 0;
  if (::waitpid(child, &status, 0) < 0) return "lost its process";
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return "";
  while (!said.empty() && (said.back() == '\n' || said.back() == ' ')) said.pop_back();
  const std::size_t last = said.rfind('\n');
  const std::string line = last == std::string::npos ? said : said.substr(last + 1);
  if (!line.empty()) return line.size() > 300 ? line.substr(0, 300) + "..." : line;
  return WIFEXITED(status) ? "status " + std::to_string(WEXITSTATUS(status)) : "killed by a signal";
}

}  // namespace

int run_speedup(const SimulateOptions& scene, const std::vector<int>& threads_list, int repeat) {
  ensure_output_directory(scene.out);
  check_writable("--out", scene.out + "/speedup.csv");  // before the runs, not after them
  check_writable("--out", scene.out + "/speedup.png");
  // rows[k]: the fastest run of threads_list[k]. Rounds alternate forward and backward
  // through the list, so that a drift of the machine's speed over the rounds falls on every
  // thread count alike.
  {
    // The task pool starts on its first use (its worker threads, its arena): done here,
    // untimed, at the largest count, so that the start falls on no row (at N = 1 it was 63 %
    // of the first row's time, counted as parallel prediction).
    const int most = *std::max_element(threads_list.begin(), threads_list.end());
    const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(most));
    tbb::parallel_for(0, 64 * most, [](int) {});
  }
  std::vector<Row> rows(threads_list.size());
  std::size_t particles = 0;
  double box_size = 0.0;
  std::string first_hash;
  int first_threads = 0;
  for (int round = 0; round < repeat; ++round) {
    for (std::size_t i = 0; i < threads_list.size(); ++i) {
      const std::size_t k = round % 2 == 0 ? i : threads_list.size() - 1 - i;
      const int t = threads_list[k];
      const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, static_cast<std::size_t>(t));
      SimulateOptions o = scene;
      o.threads = t;
      ProgressLine progress(!scene.quiet);
      const auto start = std::chrono::steady_clock::now();
      SceneRun r = run_scene(o, progress);
      particles = r.particles;
      box_size = r.box_size;
      const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const Row row{t, r.thermalize_seconds, r.aggregate_seconds, total,
                    r.thermal_parallel_seconds + r.sim->parallel_seconds(), r.sim->state_hash()};
      if (!scene.quiet) {
        std::fprintf(stderr, "fractal-ed speedup: %d thread%s%s: %.3f s\n", t, t == 1 ? "" : "s",
                     repeat > 1 ? (" (round " + std::to_string(round + 1) + ")").c_str() : "", total);
      }
      if (first_hash.empty()) {
        first_hash = row.hash;
        first_threads = t;
      } else if (row.hash != first_hash) {
        std::fprintf(stderr, "fractal-ed: error: state hash with %d threads (%s) differs from %d threads (%s): not deterministic\n",
                     t, row.hash.c_str(), first_threads, first_hash.c_str());
        return 1;
      }
      if (round == 0 || total < rows[k].total) rows[k] = row;
    }
  }
  const Row& base = rows.front();
  // Amdahl: the fraction of the first run's wall time spent in parallel prediction.
  const double fraction = base.total > 0 ? base.parallel / base.total : 0.0;
  const std::string csv = scene.out + "/speedup.csv";
  write_atomically(csv, [&](std::ostream& out) {
    // The scene on every row (a table read alone, or several concatenated, names what it
    // timed), and the threads the machine has: efficiency past them measures oversubscription.
    const std::string scene_columns = std::to_string(particles) + ',' + format_double(box_size) + ',' +
                                      format_double(packing_fraction(particles, box_size)) + ',' +
                                      (scene.initial_file.empty() ? std::to_string(scene.seed) + ',' + to_string(scene.lattice)
                                                                  : std::string(",")) +
                                      ',' + std::to_string(std::thread::hardware_concurrency());
    out << "threads,thermalize_seconds,aggregate_seconds,total_seconds,speedup,efficiency,parallel_seconds,"
           "parallel_fraction,amdahl_limit,state_hash,runs,particles,box_size,packing_fraction,seed,"
           "lattice,hardware_threads\n";
    for (const Row& r : rows) {
      const double speedup = base.total / r.total;
      const double amdahl = 1.0 / ((1.0 - fraction) + fraction / r.threads * base.threads);
      out << r.threads << ',' << format_double(r.thermalize) << ',' << format_double(r.aggregate) << ','
          << format_double(r.total) << ',' << format_double(speedup) << ','
          << format_double(speedup * base.threads / r.threads) << ',' << format_double(r.parallel) << ','
          << format_double(r.total > 0 ? r.parallel / r.total : 0.0) << ',' << format_double(amdahl) << ','
          << r.hash << ',' << repeat << ',' << scene_columns << '\n';
    }
  });
  std::printf("threads  thermalize_s  aggregate_s  total_s  speedup  efficiency  parallel_fraction\n");
  for (const Row& r : rows) {
    const double speedup = base.total / r.total;
    std::printf("%7d  %12.3f  %11.3f  %7.3f  %7.3f  %10.3f  %17.3f\n", r.threads, r.thermalize, r.aggregate, r.total,
                speedup, speedup * base.threads / r.threads, r.total > 0 ? r.parallel / r.total : 0.0);
  }
  std::printf("state hash %s for every thread count%s. Parallel fraction at %d thread%s: %.3f (Amdahl limit %.2f). "
              "Table in %s\n",
              base.hash.c_str(), repeat > 1 ? (" and run; each row the fastest of " + std::to_string(repeat) + " runs").c_str() : "",
              base.threads, base.threads == 1 ? "" : "s", fraction,
              fraction < 1.0 ? 1.0 / (1.0 - fraction) : 1e9, csv.c_str());
  if (const std::string why = draw_plot(csv, scene.out + "/speedup.png"); !why.empty()) {
    std::fprintf(stderr,
                 "fractal-ed: warning: could not draw speedup.png (tools/plot-speedup, which needs python3 with "
                 "matplotlib: %s); the table is in %s\n",
                 escape_control_bytes(why).c_str(), escape_control_bytes(csv).c_str());
  }
  return 0;
}

}  // namespace fractal::cli
