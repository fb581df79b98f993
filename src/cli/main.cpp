// fractal-ed command line. Every error a user can cause ends as one line on stderr and
// exit status 2; --help documents each flag.
#include <tbb/global_control.h>
#include <tbb/info.h>

#include <malloc.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <charconv>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <stdexcept>
#include <system_error>
#include <string>
#include <vector>

#include "analyze_command.hpp"
#include "huge_pages.hpp"
#include "fractal/initial_state.hpp"
#include "observables.hpp"
#include "simulate_command.hpp"
#include "speedup_command.hpp"

#ifndef FRACTAL_VERSION
#define FRACTAL_VERSION "unknown"
#endif

namespace {

using fractal::Lattice;
using fractal::cli::SimulateOptions;

std::atomic<bool> interrupted{false};
volatile std::sig_atomic_t interrupt_signal = 0;

extern "C" void on_signal(int signal) {
  interrupt_signal = signal;
  interrupted.store(true);
}

// SIGINT/SIGTERM finish the current event and stop the run cleanly; a second one kills.
void install_signal_handlers() {
  struct sigaction action {};
  action.sa_handler = on_signal;
  action.sa_flags = SA_RESETHAND;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

// glibc serves a block from the heap, not from its own mapping, once a freed mapping raised
// its threshold (up to 32 MB); a freed heap block is kept, not returned. The elastic phase
// frees its arrays before the aggregation allocates its own, so with the moving threshold
// the aggregation's arrays landed in the heap beside the gas's left-overs: a fixed 1 MiB
// threshold took 10 % off the peak at N = 3*10^5, nu = 0.078 (139 -> 126 MB).
void return_freed_arrays_to_the_system() { mallopt(M_MMAP_THRESHOLD, 1 << 20); }

// Exit status and message after a run that a signal stopped.
int report_interrupt(const std::string& out, bool wrote_outputs, const std::string& checkpoint) {
  const int signal = interrupt_signal;
  const char* name = signal == SIGTERM ? "SIGTERM" : "SIGINT";
  if (wrote_outputs && !checkpoint.empty()) {
    std::fprintf(stderr,
                 "fractal-ed: interrupted by %s: stopped after the current event, the state so far is in %s and in "
                 "the checkpoint; continue with: fractal-ed resume %s\n",
                 name, out.c_str(), checkpoint.c_str());
  } else if (wrote_outputs) {
    std::fprintf(stderr,
                 "fractal-ed: interrupted by %s: stopped after the current event, the state so far is in %s "
                 "(run with --checkpoint FILE to be able to resume)\n",
                 name, out.c_str());
  } else if (!checkpoint.empty()) {
    std::fprintf(stderr,
                 "fractal-ed: interrupted by %s during thermalization: the checkpoint is written; continue with: "
                 "fractal-ed resume %s\n",
                 name, checkpoint.c_str());
  } else {
    std::fprintf(stderr,
                 "fractal-ed: interrupted by %s during thermalization; nothing written to %s (run with --checkpoint "
                 "FILE to be able to resume)\n",
                 name, out.c_str());
  }
  return 128 + signal;
}

// One line on stderr: a control byte in the message (a path holding a newline) escaped.
int fail(const std::string& message) {
  std::fprintf(stderr, "fractal-ed: error: %s\n", fractal::escape_control_bytes(message).c_str());
  return 2;
}

// "" if all of `text` is a decimal number (a '+' before it allowed; no hexadecimal, which
// CLI11's conversion, strtod, would take), then in `value`; else what is wrong with it.
std::string decimal_number(const std::string& text, double& value) {
  const char* const begin = fractal::without_plus_sign(text).data();
  const char* const end = text.data() + text.size();
  const auto [stop, error] = std::from_chars(begin, end, value);
  if (error == std::errc::result_out_of_range && stop == end) return "'" + text + "' is out of range";
  if (error != std::errc{} || stop != end || begin == end) return "'" + text + "' is not a number";
  return "";
}

// A path option's value: not empty (an empty --out or --checkpoint is a mistake, not a
// request for the default).
const CLI::Validator not_empty(
    [](std::string& text) -> std::string { return text.empty() ? "must not be empty" : ""; }, "");

// A positive, finite number (CLI11's PositiveNumber prints its whole range on failure).
const CLI::Validator positive(
    [](std::string& text) -> std::string {
      double value = 0.0;
      if (std::string problem = decimal_number(text, value); !problem.empty()) return problem;
      if (!(value > 0.0) || !std::isfinite(value)) return "must be positive and finite, not " + text;
      return "";
    },
    "POSITIVE");

// A bound as a message names it.
std::string bound_text(std::uint64_t value) { return value == UINT64_MAX ? "2^64 - 1" : std::to_string(value); }

// "" if all of `text` is a whole decimal number from `least` to `most` (a '+' before it
// allowed), then in `value`; else the message.
std::string whole_number(const std::string& text, std::uint64_t least, std::uint64_t most, std::uint64_t& value) {
  const char* const begin = fractal::without_plus_sign(text).data();
  const char* const end = text.data() + text.size();
  const auto [stop, error] = std::from_chars(begin, end, value);
  if (error != std::errc{} || stop != end || begin == end || value < least || value > most) {
    return "must be a whole number from " + bound_text(least) + " to " + bound_text(most) + ", not '" + text + "'";
  }
  return "";
}

// A whole decimal number from `least` to `most`, rewritten without a sign or leading zeros:
// a transform, so that CLI11 converts the rewritten text (CLI11 2.1 reads "-1" into a
// uint64_t as 2^64 - 1 and "010" as octal 8, cannot convert "-1" into a uint32_t, and its
// Range calls a word "not in range"). Its description is empty: the option's type name and
// help say what it takes, without CLI11's "UINT:UINT in [1 - 18446744073709551615]".
CLI::Validator whole(std::uint64_t least, std::uint64_t most) {
  return CLI::Validator(
      [least, most](std::string& text) -> std::string {
        std::uint64_t value = 0;
        if (std::string problem = whole_number(text, least, most, value); !problem.empty()) return problem;
        text = std::to_string(value);
        return "";
      },
      "");
}

// "a,b,c" split at the commas, empty pieces kept (so that "1,,2" is an error, not "1,2").
std::vector<std::string> split_commas(const std::string& text) {
  std::vector<std::string> pieces;
  for (std::size_t start = 0;;) {
    const std::size_t comma = text.find(',', start);
    pieces.push_back(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) return pieces;
    start = comma + 1;
  }
}

// A comma-separated list whose every value `check` accepts (it returns "" or the problem).
// (No description: the option's type name shows the form.)
CLI::Validator list_of(std::string (*check)(const std::string&)) {
  return CLI::Validator(
      [check](std::string& text) -> std::string {
        for (const std::string& piece : split_commas(text)) {
          if (const std::string problem = check(piece); !problem.empty()) return problem;
        }
        return "";
      },
      "");
}

// A count in a list: a whole number from 1 to `most` ("" or the problem).
std::string check_count(const std::string& text, std::uint64_t most) {
  if (text.empty()) return "empty value in the list";
  std::uint64_t value = 0;
  return whole_number(text, 1, most, value);
}
// A number of clusters (1 to 2^32 - 1) and a thread count (1 to 4096).
std::string check_cluster_count(const std::string& text) { return check_count(text, UINT32_MAX); }

std::string check_thread_count(const std::string& text) { return check_count(text, 4096); }

// A time of the aggregation: finite and not negative.
std::string check_aggregation_time(const std::string& text) {
  if (text.empty()) return "empty value in the list";
  double value = 0.0;
  if (std::string problem = decimal_number(text, value); !problem.empty()) return problem;
  if (!(value >= 0.0) || !std::isfinite(value)) return "times must be finite and >= 0, not " + text;
  return "";
}

// How the elastic phase runs (never what it computes), for simulate and resume.
void add_gas_strips(CLI::App* cmd, std::uint32_t& strips, std::uint32_t& filter_lanes) {
  cmd->add_option("--gas-strips", strips,
                  "Elastic phase in this many strips of the box, run in parallel, each at least 8 rows of cells (0: "
                  "one per thread, each at least 64 rows, so small boxes run serially; 1: serial). The run is the "
                  "same for any value")
      ->type_name("S")
      ->default_val(0)
      ->transform(whole(0, 64));
  cmd->add_option("--gas-filter-lanes", filter_lanes,
                  "The most candidates the elastic phase's filter tests at once: 8 where the CPU runs AVX-512 "
                  "(dilute gases; else 4 where it runs AVX, else 2), or at most 4 or 2, to time one against another. "
                  "The run is the same for any (summary.json: gas_filter_lanes)")
      ->type_name("2|4|8")
      ->default_val(8)
      ->transform(whole(2, 8))
      ->check(CLI::IsMember({2u, 4u, 8u}).description(""));
}

// Run limits and validation mode, for simulate and resume.
void add_limits(CLI::App* cmd, double& max_time, std::uint64_t& max_events, std::uint64_t& validate_every) {
  cmd->add_option("--max-time", max_time,
                  "Stop aggregation before the first event later than this time, in units of d/v counted from the "
                  "start of aggregation (outputs show the state then)")
      ->check(positive);
  cmd->add_option("--max-events", max_events,
                  "Stop each phase after this many events (popped, stale included): a thermalization stopped so is "
                  "followed by the aggregation, itself stopped after as many (1 to 2^64 - 1)")
      ->type_name("N")
      ->transform(whole(1, UINT64_MAX));
  cmd->add_option("--validate", validate_every,
                  "Validation mode, off unless given: check invariants (no overlap between clusters, momentum, "
                  "energy, bookkeeping, trees) every EVERY events (1000 when given alone); a violation stops the "
                  "run, status 3")
      ->expected(0, 1)
      ->default_str("1000")  // the value of a bare --validate, not a default: no validation unless given
      ->option_text("[=EVERY]")
      ->transform(whole(1, UINT64_MAX));
}

// How often a run with a checkpoint file rewrites it, for simulate and resume.
CLI::Option* add_checkpoint_every(CLI::App* cmd, double& checkpoint_every) {
  return cmd->add_option("--checkpoint-every", checkpoint_every, "Seconds of wall time between checkpoints")
      ->default_val(600)
      ->check(positive);
}

// The scene flags shared by simulate and speedup.
struct SceneFlags {
  SimulateOptions options;
  double packing_fraction = 0.0;
  double box_size = 0.0;
  std::string lattice_name = "square";
  CLI::Option* nu = nullptr;
  CLI::Option* box = nullptr;
  CLI::Option* initial = nullptr;

  void add_to(CLI::App* cmd, bool with_threads) {
    SimulateOptions& o = options;
    auto* particles = cmd->add_option("-n,--particles", o.particles, "Number of particles N (1 to 4294967294)")
                          ->type_name("N")
                          ->default_val(10000)
                          ->transform(whole(1, UINT32_MAX - 1));
    nu = cmd->add_option("--packing-fraction", packing_fraction,
                         "Packing fraction nu = N pi / (4 L^2) (default 0.0078); sets the box side L")
             ->check(positive);
    box = cmd->add_option("--box-size", box_size,
                          "Box side L in particle diameters, instead of --packing-fraction; required with --initial")
              ->check(positive);
    nu->excludes(box);
    auto* seed = cmd->add_option("--seed", o.seed,
                                 "Seed of the velocity generator (mt19937_64; the stream is defined by the seed)")
        ->type_name("S")
        ->default_val(1)
        ->transform(whole(0, UINT64_MAX));
    // By name: CLI11 2.1 prints a uint8_t enum's values as raw bytes.
    auto* lattice = cmd->add_option("--lattice", lattice_name,
                                    "Initial lattice: square (holds nu <= pi/4 at best, less where N is not a square "
                                    "number) or hexagonal (nu <= pi/(2 sqrt 3) at best)")
                        ->transform(CLI::IsMember({"square", "hexagonal"}, CLI::ignore_case))
                        ->default_str("square");
    auto* thermalize = cmd->add_option("--thermalize-collisions", o.thermalize_collisions,
                                       "Elastic phase: run until every particle has collided K times (0 skips it)")
                           ->type_name("K")
                           ->default_val(10)
                           ->transform(whole(0, UINT32_MAX));
    initial = cmd->add_option("--initial", o.initial_file,
                              "Start aggregation from a CSV file with header x,y,vx,vy in any order (row k = particle k; "
                              "or the row with id k where an id column lists 0 ... N-1 once each, as a run's "
                              "initial.csv does; another id column is ignored, with a warning), used exactly as "
                              "given (no thermalization, no momentum removal); needs --box-size")
                  ->check(CLI::ExistingFile);
    initial->excludes(nu)->excludes(lattice)->excludes(thermalize)->excludes(particles)->excludes(seed);
    if (with_threads) {
      const int hardware_threads = tbb::info::default_concurrency();
      o.threads = hardware_threads;
      cmd->add_option("--threads", o.threads,
                      "Worker threads (1 to 4096) of the parallel predictor and of the elastic phase's strips "
                      "(default: all hardware threads); the results are the same for any value")
          ->type_name("T")
          ->transform(whole(1, 4096))
          ->default_str(std::to_string(hardware_threads));
      add_gas_strips(cmd, o.gas_strips, o.gas_filter_lanes);
    }
    add_limits(cmd, o.max_time, o.max_events, o.validate_every);
    cmd->add_flag("-q,--quiet", o.quiet, "No progress display on stderr (warnings and errors still print)");
  }

  // Checks across flags; returns an error message or "".
  std::string finish() {
    options.lattice = lattice_name == "hexagonal" ? Lattice::hexagonal : Lattice::square;
    if (*initial && !*box) return "--initial needs --box-size (the side of the periodic box)";
    if (*nu) options.packing_fraction = packing_fraction;
    if (*box) options.box_size = box_size;
    return "";
  }
};

}  // namespace

int main(int argc, char** argv) {
  try {
    fractal::cli::restart_with_huge_pages(argv);
  } catch (const std::invalid_argument& e) {
    return fail(e.what());
  }
  return_freed_arrays_to_the_system();
  CLI::App app{"fractal-ed " FRACTAL_VERSION
               ": exact event-driven simulation of fractal cluster formation in a 2D periodic box "
               "(Gonzalez, Thornton & Luding). Units: particle diameter d = 1, mass m = 1."};
  app.set_version_flag("--version", FRACTAL_VERSION);
  app.footer(
      "Environment: FRACTAL_HUGE_PAGES=1 (the default) runs with glibc's malloc in transparent huge pages "
      "(fractal-ed starts itself again with GLIBC_TUNABLES=glibc.malloc.hugetlb=1; a GLIBC_TUNABLES that already "
      "names glibc.malloc.hugetlb is left as it is); FRACTAL_HUGE_PAGES=0 keeps 4 KiB pages. The results are the "
      "same either way.");
  app.require_subcommand(1);

  SceneFlags simulate_flags;
  CLI::App* sim = app.add_subcommand(
      "simulate",
      "Place N disks on a lattice with random velocities, thermalize them with elastic collisions, then let "
      "touching clusters stick until one cluster is left. Writes summary.json (with the observables that "
      "`analyze` computes), initial.csv, final.csv, timeseries.csv (and merges.csv, snapshots/) to --out.");
  simulate_flags.add_to(sim, true);
  sim->add_flag("--log-merges", simulate_flags.options.log_merges,
                "Also write merges.csv: time,particle_i,particle_j,cluster_size");
  sim->add_option("--out", simulate_flags.options.out, "Output directory (created if missing)")
      ->default_val("out")
      ->check(not_empty);
  CLI::Option* checkpoint = sim->add_option("--checkpoint", simulate_flags.options.checkpoint,
                  "Checkpoint file: the whole run state (either phase), written atomically every --checkpoint-every "
                  "seconds, on SIGINT/SIGTERM and when a limit stops the run; continue with `fractal-ed resume FILE`")
      ->check(not_empty);
  add_checkpoint_every(sim, simulate_flags.options.checkpoint_every)->needs(checkpoint);
  std::string snapshot_clusters_text, snapshot_times_text;  // checked lists, converted after parsing
  sim->add_option("--snapshots-at-clusters", snapshot_clusters_text,
                  "Comma-separated cluster counts, e.g. 400,100,2: when the number of clusters first becomes <= "
                  "each value (a value >= N: the start of aggregation), write the configuration at that merge's "
                  "time to OUT/snapshots/clusters_NNNNNN.xyz (extended XYZ for OVITO: species, pos, radius, "
                  "cluster, velo; Time= and clusters= in the comment line) and .csv (particle,x,y,vx,vy,cluster), "
                  "named by the number of clusters; summary.json lists them with the mass-radius fit over their "
                  "clusters. A resumed run writes the ones not yet taken")
      ->type_name("N,N,...")
      ->check(list_of(check_cluster_count));
  sim->add_option("--snapshots-at-times", snapshot_times_text,
                  "Comma-separated aggregation times: write the configuration at each time (after every event "
                  "at or before it) to OUT/snapshots/time_T.xyz and .csv, as --snapshots-at-clusters")
      ->type_name("T,T,...")
      ->check(list_of(check_aggregation_time));

  fractal::cli::ResumeOverrides resume;
  std::string resume_file;
  resume.threads = tbb::info::default_concurrency();
  CLI::App* resume_cmd = app.add_subcommand(
      "resume", "Continue a run from its checkpoint to the end: the final state hash equals that of the run "
                "without interruption, for any --threads. Writes the outputs to the run's own output directory "
                "(where simulate made it, wherever resume runs), or to --out, into "
                "which it also copies what the run wrote before the checkpoint (initial.csv, the snapshots taken).");
  resume_cmd->add_option("checkpoint", resume_file, "Checkpoint file written by simulate --checkpoint")
      ->required()
      ->check(CLI::ExistingFile);
  resume_cmd->add_option("--out", resume.out, "Output directory (default: the run's own)")->check(not_empty);
  resume_cmd->add_option("--threads", resume.threads,
                         "Worker threads, 1 to 4096 (default: all hardware threads); the results are the same for any "
                         "value")
      ->type_name("T")
      ->transform(whole(1, 4096))
      ->default_str(std::to_string(resume.threads));
  add_gas_strips(resume_cmd, resume.gas_strips, resume.gas_filter_lanes);
  add_checkpoint_every(resume_cmd, resume.checkpoint_every);
  add_limits(resume_cmd, resume.max_time, resume.max_events, resume.validate_every);
  resume_cmd->add_flag("-q,--quiet", resume.quiet, "No progress display on stderr (warnings and errors still print)");

  SceneFlags speedup_flags;
  std::vector<int> threads_list{1, 2};
  CLI::App* speed = app.add_subcommand(
      "speedup",
      "Run the same scene at each thread count of --threads-list, fail (status 1) if the state hashes differ, "
      "and write speedup.csv and speedup.png: wall time per phase, speedup and efficiency against the first "
      "count, and the fraction of wall time in parallel prediction (the Amdahl limit).");
  speedup_flags.add_to(speed, false);
  std::string threads_list_text;  // a checked list, converted after parsing
  speed->add_option("--threads-list", threads_list_text, "Thread counts to run, comma separated (first is the baseline)")
      ->type_name("T,T,...")
      ->check(list_of(check_thread_count))
      ->default_str("1,2");
  int speedup_repeat = 1;
  speed->add_option("--repeat", speedup_repeat,
                    "Run the whole list K times, interleaved (forward, then backward), and report each thread count's "
                    "fastest run: on a shared or noisy machine single runs differ by more than the effect measured")
      ->type_name("K")
      ->transform(whole(1, 1000))
      ->default_val(1);
  speed->add_option("--out", speedup_flags.options.out, "Output directory for speedup.csv and speedup.png")
      ->default_val("out/speedup")
      ->check(not_empty);

  std::string analyze_dir;
  std::uint32_t analyze_centres = fractal::cli::kDefaultCentres;
  std::uint64_t analyze_seed = fractal::cli::kDefaultCentreSeed;
  CLI::App* analyze = app.add_subcommand(
      "analyze",
      "Recompute the observables of a finished run from OUTDIR/final.csv, summary.json and timeseries.csv: "
      "fractal dimension of the largest cluster (the paper's counting method; centres anywhere, in the inner and "
      "in the outer third), mass-radius over clusters (of the final state and of each snapshot in summary.json), "
      "power laws of mean cluster size and kinetic energy. Writes OUTDIR/analysis.json, OUTDIR/mass_radius.csv (N(r)) "
      "and OUTDIR/clusters.csv (every cluster's size and Rg); "
      "with the default --centres and --seed the numbers equal summary.json's \"observables\".");
  analyze->add_option("outdir", analyze_dir, "Output directory of a simulate run")->required();
  analyze->add_option("--centres", analyze_centres, "Number K of randomly chosen centres per centre set")
      ->type_name("K")
      ->default_val(fractal::cli::kDefaultCentres)
      ->transform(whole(1, 1000000));
  analyze->add_option("--seed", analyze_seed, "Seed of the mt19937_64 that picks the centres")
      ->type_name("S")
      ->default_val(fractal::cli::kDefaultCentreSeed)
      ->transform(whole(0, UINT64_MAX));

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    // A mistyped command ("simulat") is otherwise "A subcommand is required".
    if (argc > 1 && argv[1][0] != '-' && app.get_subcommands().empty()) {
      return fail(std::string("unknown command '") + argv[1] + "' (commands: simulate, resume, analyze, speedup; see fractal-ed --help)");
    }
    // simulate's flags that speedup does not take get their reason, not CLI11's "arguments
    // were not expected: 2 --threads" (the extras listed backwards).
    if (speed->parsed()) {
      for (int k = 2; k < argc; ++k) {
        const std::string_view arg = argv[k];
        for (const char* flag : {"--threads", "--gas-strips", "--gas-filter-lanes", "--log-merges"}) {
          if (arg == flag || (arg.starts_with(flag) && arg[std::strlen(flag)] == '=')) {
            return fail(std::string(flag) + " is not a flag of speedup (it runs the scene at each count of "
                        "--threads-list, with the default strips and filter, and logs no merges; see fractal-ed "
                        "speedup --help)");
          }
        }
      }
    }
    std::string where = sim->parsed()          ? "simulate "
                        : speed->parsed()        ? "speedup "
                        : analyze->parsed()      ? "analyze "
                        : resume_cmd->parsed()   ? "resume "
                                                 : "";
    return fail(std::string(e.what()) + " (see fractal-ed " + where + "--help)");
  }

  try {
    if (*sim) {
      if (const std::string error = simulate_flags.finish(); !error.empty()) return fail(error);
      if (!snapshot_clusters_text.empty()) {
        for (const std::string& v : split_commas(snapshot_clusters_text)) {
          simulate_flags.options.snapshots_at_clusters.push_back(static_cast<std::uint32_t>(std::stoull(v)));
        }
      }
      if (!snapshot_times_text.empty()) {
        for (const std::string& v : split_commas(snapshot_times_text)) {
          double t = 0.0;
          CLI::detail::lexical_cast(v, t);
          simulate_flags.options.snapshots_at_times.push_back(t);
        }
      }
      install_signal_handlers();
      simulate_flags.options.interrupt = &interrupted;
      const SimulateOptions& o = simulate_flags.options;
      const tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                                        static_cast<std::size_t>(o.threads));
      const int status = fractal::cli::run_simulate(o);
      return status == 0 ? 0 : report_interrupt(o.out, status == fractal::cli::kInterruptedWithOutputs, o.checkpoint);
    }
    if (*resume_cmd) {
      install_signal_handlers();
      resume.interrupt = &interrupted;
      const tbb::global_control threads(tbb::global_control::max_allowed_parallelism,
                                        static_cast<std::size_t>(resume.threads));
      const int status = fractal::cli::run_resume(resume_file, resume);
      return status == 0 ? 0
                         : report_interrupt(resume.out.empty() ? "the run's output directory" : resume.out,
                                            status == fractal::cli::kInterruptedWithOutputs, resume_file);
    }
    if (*analyze) return fractal::cli::run_analyze(analyze_dir, analyze_centres, analyze_seed);
    if (*speed) {
      if (const std::string error = speedup_flags.finish(); !error.empty()) return fail(error);
      if (!threads_list_text.empty()) {
        threads_list.clear();
        for (const std::string& v : split_commas(threads_list_text)) {
          const int t = std::stoi(v);
          // (a count run twice would be a row compared with itself, and the baseline's twin)
          if (std::find(threads_list.begin(), threads_list.end(), t) != threads_list.end())
            return fail("--threads-list " + threads_list_text + ": " + std::to_string(t) + " is listed twice");
          threads_list.push_back(t);
        }
      }
      return fractal::cli::run_speedup(speedup_flags.options, threads_list, speedup_repeat);
    }
  } catch (const fractal::InputError& e) {
    return fail(e.what());
  } catch (const std::logic_error& e) {
    std::fprintf(stderr, "fractal-ed: validation failed %s\n", e.what());
    return 3;
  } catch (const std::bad_alloc&) {
    return fail("out of memory");
  }
  return 0;
}
