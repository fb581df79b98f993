// The `speedup` subcommand: the same scene at several thread counts, hashes compared,
// wall times, speedup, efficiency and the Amdahl fraction written to speedup.csv/.png.
#pragma once

#include <vector>

#include "simulate_command.hpp"

namespace fractal::cli {

int run_speedup(const SimulateOptions& scene, const std::vector<int>& threads_list);

}  // namespace fractal::cli
