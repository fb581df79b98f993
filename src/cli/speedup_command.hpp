// The `speedup` subcommand: the same scene at several thread counts, hashes compared,
// wall times, speedup, efficiency and the Amdahl fraction written to speedup.csv/.png.
#pragma once

#include <vector>

#include "simulate_command.hpp"

namespace fractal::cli {

// Runs the list `repeat` times (rounds alternate direction) and reports each count's fastest run.
int run_speedup(const SimulateOptions& scene, const std::vector<int>& threads_list, int repeat);

}  // namespace fractal::cli
