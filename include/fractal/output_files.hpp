// Writing run outputs so that no file is ever left half-written: each file is written to a
// temporary name in the same directory, flushed, checked and renamed over the target.
#pragma once

#include <functional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "fractal/particle_state.hpp"
#include "fractal/simulation.hpp"

namespace fractal {

// The name a file is written under before it is renamed to path (this process's own):
// path, kTemporaryMark, then the process id.
inline constexpr std::string_view kTemporaryMark = ".tmp.";
std::string temporary_path(const std::string& path);

// The temporaries in `directory` (not below it) that a killed process left: files named
// NAME.tmp.PID, as temporary_path() names them, whose process no longer runs (and is not this
// one), sorted. A folder that cannot be read has none.
std::vector<std::string> leftover_temporaries(const std::string& directory);
// Throws InputError naming the path if something other than a directory has that name.
void check_directory_path(const std::string& directory);

// Throws InputError naming the path if the directory cannot be created or written.
void ensure_output_directory(const std::string& directory);

// Throws InputError ("LABEL PATH: why") unless a file can be written at path as
// write_atomically() writes one: path is not a directory, and its directory takes a new file.
// (For the paths a run will write, checked before it starts instead of failing at its end.)
void check_writable(const std::string& label, const std::string& path);

// Writes `path` atomically through `write`; throws InputError on any failure (the target is
// then untouched and the temporary removed).
void write_atomically(const std::string& path, const std::function<void(std::ostream&)>& write);

// A run's files, each written beside its final name as write_atomically() writes one, and
// renamed into place together by commit(): a run that fails before then (an error, a full
// disk) leaves an earlier run's files in their folder as they were, not half replaced. The
// destructor removes what was not committed (a killed process leaves its PATH.tmp.PID).
class StagedFiles {
 public:
  StagedFiles() = default;
  StagedFiles(const StagedFiles&) = delete;
  StagedFiles& operator=(const StagedFiles&) = delete;
  ~StagedFiles();

  // Writes path's temporary through `write` (again, for a path already staged); throws
  // InputError on failure, as write_atomically() does.
  void write(const std::string& path, const std::function<void(std::ostream&)>& write);
  // Stages a file whose temporary (temporary_path(path)) the caller wrote itself.
  void adopt(const std::string& path);
  // Renames the staged files into place, in the order first staged (a run stages its
  // summary.json last); throws InputError at the first that cannot be.
  void commit();
  // Removes the staged files' temporaries (the destructor does too).
  void discard();

 private:
  std::vector<std::string> paths_;
};

// Shortest decimal that reads back as the same double.
std::string format_double(double value);

void write_particles_csv(std::ostream& out, const ParticleState& state);  // id,x,y,vx,vy
void write_final_csv(std::ostream& out, const ParticleState& state,
                     const std::vector<std::uint32_t>& cluster_of);        // id,x,y,cluster
// time,clusters,mean_cluster_size,weight_average_cluster_size,kinetic_energy_per_particle
void write_time_series_csv(std::ostream& out, const std::vector<TimeSample>& series);
// Extended XYZ (OVITO, ASE, ParaView through ASE): the box as Lattice with pbc="T T F", one
// line per particle (species P, position with z = 0, radius 0.5, cluster id, velocity), the
// time and number of clusters in the comment line.
void write_snapshot_xyz(std::ostream& out, const Snapshot& snapshot);
void write_snapshot_csv(std::ostream& out, const Snapshot& snapshot);  // particle,x,y,vx,vy,cluster
void write_merges_csv(std::ostream& out, const std::vector<MergeRecord>& merges);

}  // namespace fractal
