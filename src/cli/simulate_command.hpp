// The `simulate` subcommand: builds the initial state, thermalizes, aggregates and writes
// every output. Options arrive validated by the command line (main.cpp).
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "fractal/initial_state.hpp"

namespace fractal::cli {

struct SimulateOptions {
  std::size_t particles = 10000;
  std::optional<double> packing_fraction;  // default 0.0078 when no box size is given
  std::optional<double> box_size;
  std::uint64_t seed = 1;
  Lattice lattice = Lattice::square;
  std::uint32_t thermalize_collisions = 10;
  std::string initial_file;
  int threads = 1;
  std::string out = "out";
  bool log_merges = false;
  bool quiet = false;
};

// Returns the process exit status; throws InputError for errors the user caused.
int run_simulate(const SimulateOptions& options);

}  // namespace fractal::cli
