// Writing run outputs so that no file is ever left half-written: each file is written to a
// temporary name in the same directory, flushed, checked and renamed over the target.
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "fractal/particle_state.hpp"
#include "fractal/simulation.hpp"

namespace fractal {

// Throws InputError naming the path if the directory cannot be created or written.
void ensure_output_directory(const std::string& directory);

// Writes `path` atomically through `write`; throws InputError on any failure (the target is
// then untouched and the temporary removed).
void write_atomically(const std::string& path, const std::function<void(std::ostream&)>& write);

// Shortest decimal that reads back as the same double.
std::string format_double(double value);

void write_particles_csv(std::ostream& out, const ParticleState& state);  // id,x,y,vx,vy
void write_final_csv(std::ostream& out, const ParticleState& state,
                     const std::vector<std::uint32_t>& cluster_of);        // id,x,y,cluster
void write_time_series_csv(std::ostream& out, const std::vector<TimeSample>& series);
void write_merges_csv(std::ostream& out, const std::vector<MergeRecord>& merges);

}  // namespace fractal
