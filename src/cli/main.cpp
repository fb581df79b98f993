// fractal-ed command line. Every error a user can cause ends as one line on stderr and
// exit status 2; --help documents each flag.
#include <tbb/global_control.h>
#include <tbb/info.h>

#include <CLI/CLI.hpp>
#include <cstdio>
#include <map>
#include <memory>

#include "fractal/initial_state.hpp"
#include "simulate_command.hpp"

#ifndef FRACTAL_VERSION
#define FRACTAL_VERSION "unknown"
#endif

namespace {

int fail(const std::string& message) {
  std::fprintf(stderr, "fractal-ed: error: %s\n", message.c_str());
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  using fractal::Lattice;
  CLI::App app{"fractal-ed " FRACTAL_VERSION
               ": exact event-driven simulation of fractal cluster formation in a 2D periodic box "
               "(Gonzalez, Thornton & Luding). Units: particle diameter d = 1, mass m = 1."};
  app.set_version_flag("--version", FRACTAL_VERSION);
  app.require_subcommand(1);

  fractal::cli::SimulateOptions o;
  const int hardware_threads = tbb::info::default_concurrency();
  o.threads = hardware_threads;
  double packing_fraction = 0.0, box_size = 0.0;
  CLI::App* sim = app.add_subcommand(
      "simulate",
      "Place N disks on a lattice with random velocities, thermalize them with elastic collisions, then let "
      "touching clusters stick until one cluster is left. Writes summary.json, initial.csv, final.csv, "
      "timeseries.csv (and merges.csv) to --out.");
  sim->add_option("-n,--particles", o.particles, "Number of particles N (>= 1)")
      ->default_val(10000)
      ->check(CLI::Range(std::size_t{1}, std::size_t{UINT32_MAX - 1}));
  auto* nu = sim->add_option("--packing-fraction", packing_fraction,
                             "Packing fraction nu = N pi / (4 L^2) (default 0.0078); sets the box side L")
                 ->check(CLI::PositiveNumber);
  auto* box = sim->add_option("--box-size", box_size,
                              "Box side L in particle diameters, instead of --packing-fraction; required with --initial")
                  ->check(CLI::PositiveNumber);
  nu->excludes(box);
  sim->add_option("--seed", o.seed, "Seed of the velocity generator (mt19937_64; the stream is defined by the seed)")
      ->default_val(1);
  const std::map<std::string, Lattice> lattices{{"square", Lattice::square}, {"hexagonal", Lattice::hexagonal}};
  auto* lattice = sim->add_option("--lattice", o.lattice,
                                  "Initial lattice: square (holds nu <= pi/4) or hexagonal (nu <= pi/(2 sqrt 3))")
                      ->transform(CLI::CheckedTransformer(lattices, CLI::ignore_case))
                      ->default_str("square");
  auto* thermalize = sim->add_option("--thermalize-collisions", o.thermalize_collisions,
                                     "Elastic phase: run until every particle has collided K times (0 skips it)")
                         ->default_val(10);
  auto* initial = sim->add_option("--initial", o.initial_file,
                                  "Start aggregation from a CSV file with header x,y,vx,vy (row = particle id), "
                                  "used exactly as given (no thermalization, no momentum removal); needs --box-size")
                      ->check(CLI::ExistingFile);
  initial->excludes(nu)->excludes(lattice)->excludes(thermalize);
  auto* particles = sim->get_option("--particles");
  initial->excludes(particles);
  sim->add_option("--threads", o.threads,
                  "Worker threads for the parallel predictor (default: all hardware threads)")
      ->check(CLI::Range(1, 4096))
      ->default_str(std::to_string(hardware_threads));
  sim->add_option("--out", o.out, "Output directory (created if missing)")->default_val("out");
  sim->add_flag("--log-merges", o.log_merges, "Also write merges.csv: time,particle_i,particle_j,cluster_size");
  sim->add_flag("-q,--quiet", o.quiet, "No progress display on stderr");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    return fail(std::string(e.what()) + " (see fractal-ed " + (sim->parsed() ? "simulate " : "") + "--help)");
  }

  try {
    if (*sim) {
      if (*initial && !*box) return fail("--initial needs --box-size (the side of the periodic box)");
      if (*nu) o.packing_fraction = packing_fraction;
      if (*box) o.box_size = box_size;
      const tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                                        static_cast<std::size_t>(o.threads));
      return fractal::cli::run_simulate(o);
    }
  } catch (const fractal::InputError& e) {
    return fail(e.what());
  } catch (const std::bad_alloc&) {
    return fail("out of memory");
  }
  return 0;
}
