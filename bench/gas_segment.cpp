// Wall time of a segment of the elastic gas, for A/B comparisons of the event loop: builds
// the gas from a state (the square lattice of `simulate`, or a CSV with header x,y,vx,vy such
// as a run's initial.csv, which is thermalized), runs SKIP events untimed, then times EVENTS
// more. One line on stdout: seconds, ns per event, collisions in the timed segment (with
// more than one strip, a second line: the rounds and the events they kept and undid).
//
//   gas_segment N NU SKIP EVENTS                 lattice of N disks at packing fraction NU, seed 1
//   gas_segment --initial FILE BOX SKIP EVENTS   a state from a CSV in a box of side BOX
//   gas_segment --strips S ...                   the gas in S strips (default: one per thread, each
//                                                at least 64 rows of cells: small boxes run one)
//   gas_segment --filter-lanes L ...             the candidate filter L = 8, 4 or 2 lanes wide at most
//                                                (default 8, as simulate's --gas-filter-lanes)
//
// With strips, the clock starts at the first round boundary at or after SKIP events. Like
// fractal-ed, it runs in transparent huge pages (FRACTAL_HUGE_PAGES=0: 4 KiB pages), so that
// its segments time what a simulate run's elastic phase does.
//
// A benchmark, not a test: on a shared VM repeat each side several times, alternating.
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <stdexcept>
#include <string>

#include "fractal/elastic_gas.hpp"
#include "fractal/initial_state.hpp"
#include "huge_pages.hpp"

namespace {

// An argument as a number, or an exception that names it (std::stoull / std::stod say only
// their own name).
template <class Parse>
auto number(const char* what, const char* text, Parse parse) {
  try {
    std::size_t used = 0;
    const auto value = parse(std::string(text), &used);
    if (text[used] == '\0') return value;
  } catch (const std::logic_error&) {  // invalid_argument, out_of_range
  }
  throw std::invalid_argument(std::string(what) + " '" + text + "' is not a number of the right kind");
}
std::uint64_t whole(const char* what, const char* text) {
  if (text[0] == '-') throw std::invalid_argument(std::string(what) + " '" + text + "' is negative");
  return number(what, text, [](const std::string& t, std::size_t* used) { return std::stoull(t, used); });
}
double real(const char* what, const char* text) {
  return number(what, text, [](const std::string& t, std::size_t* used) { return std::stod(t, used); });
}

}  // namespace

int main(int argc, char** argv) {
  using namespace fractal;
  try {
    fractal::cli::restart_with_huge_pages(argv);
    std::uint32_t strips = 0, lanes = 8;
    while (argc > 2 && (std::string(argv[1]) == "--strips" || std::string(argv[1]) == "--filter-lanes")) {
      if (std::string(argv[1]) == "--strips") {
        strips = static_cast<std::uint32_t>(whole("S", argv[2]));
      } else {
        lanes = static_cast<std::uint32_t>(whole("L", argv[2]));
        if (lanes != 2 && lanes != 4 && lanes != 8) throw std::invalid_argument("L must be 2, 4 or 8");
      }
      argv += 2;
      argc -= 2;
    }
    if (argc != 5 && argc != 6) {
      std::fprintf(stderr,
                   "usage: gas_segment [--strips S] [--filter-lanes L] N NU SKIP EVENTS | gas_segment [--strips S] "
                   "[--filter-lanes L] --initial FILE BOX SKIP EVENTS\n");
      return 2;
    }
    const bool from_file = std::string(argv[1]) == "--initial";
    if (from_file != (argc == 6)) {
      std::fprintf(stderr, "gas_segment: --initial takes FILE BOX SKIP EVENTS\n");
      return 2;
    }
    const int k = from_file ? 3 : 2;
    const std::uint64_t skip = whole("SKIP", argv[k + 1]), events = whole("EVENTS", argv[k + 2]);
    if (skip % 4096 != 0) {  // the hook that starts the clock runs every 4096 events
      std::fprintf(stderr, "gas_segment: SKIP must be a multiple of 4096\n");
      return 2;
    }
    ParticleState start;
    if (from_file) {
      start = read_initial_csv(argv[2], real("BOX", argv[3]));
    } else {
      const std::size_t n = whole("N", argv[1]);
      start = make_lattice(n, box_size_for(n, real("NU", argv[2])), Lattice::square);
      assign_random_velocities(start, 1);
    }
    SimulationOptions options;
    options.max_events = skip + events;
    options.gas_strips = strips;
    options.filter_lanes = lanes;
    std::chrono::steady_clock::time_point started;
    std::uint64_t collisions_before = 0, events_before = 0;
    bool timing = skip == 0;
    const ElasticGas* running = nullptr;
    options.between_events = [&] {  // called before every 4096th event (strips: about)
      if (running != nullptr && !timing && running->counters().events >= skip) {
        timing = true;
        started = std::chrono::steady_clock::now();
        collisions_before = running->counters().elastic_collisions;
        events_before = running->counters().events;
      }
    };
    ElasticGas gas(std::move(start), options);
    running = &gas;
    if (skip == 0) started = std::chrono::steady_clock::now();
    gas.thermalize(UINT32_MAX);
    if (gas.counters().events <= skip) {
      std::fprintf(stderr, "gas_segment: the gas stopped after %llu events, before the timed segment\n",
                   static_cast<unsigned long long>(gas.counters().events));
      return 2;
    }
    const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
    const std::uint64_t timed = gas.counters().events - (skip == 0 ? 0 : events_before);
    std::printf("%.3f s for %llu events, %.1f ns/event, %llu collisions\n", seconds,
                static_cast<unsigned long long>(timed), 1e9 * seconds / static_cast<double>(timed),
                static_cast<unsigned long long>(gas.counters().elastic_collisions - collisions_before));
    const ElasticGas::StripRuns runs = gas.strip_runs();
    if (runs.strips > 1) {
      std::printf("%u strips: %llu rounds (%llu undone), %llu events in rounds, %llu undone\n", runs.strips,
                  static_cast<unsigned long long>(runs.rounds), static_cast<unsigned long long>(runs.undone_rounds),
                  static_cast<unsigned long long>(runs.round_events), static_cast<unsigned long long>(runs.undone_events));
    }
    return 0;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "gas_segment: %s\n", e.what());
    return 2;
  }
}
