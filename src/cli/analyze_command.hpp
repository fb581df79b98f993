// The `analyze` subcommand: recomputes the observables of a run from its output files
// (final.csv, summary.json, timeseries.csv and the snapshot CSVs summary.json lists) and
// writes analysis.json and mass_radius.csv next to them. Deterministic: the same files,
// centres and seed give the same bytes (and, with the defaults, the numbers simulate put
// under "observables" in summary.json).
#pragma once

#include <cstdint>
#include <string>

namespace fractal::cli {

// Returns 0 on success; throws InputError (one line naming the file) for a missing
// directory or file and for malformed contents.
int run_analyze(const std::string& out_dir, std::uint32_t centres, std::uint64_t seed);

}  // namespace fractal::cli
