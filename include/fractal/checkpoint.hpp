// Checkpoint files: the saved engine state plus the run's context (its parameters, as JSON
// text), framed by a magic string, a format version, the payload length and an XXH3-64
// checksum of the payload. Written to a temporary file, fsync'ed and renamed, so a
// checkpoint on disk is always complete; a truncated or altered one is rejected.
#pragma once

#include <string>
#include <string_view>

namespace fractal {

class StagedFiles;

struct Checkpoint {
  std::string context;  // JSON written by the command line
  std::string state;    // Simulation::save()
  std::string extra;    // phase data of the command line (the elastic phase's particle order)
};

// Throws InputError naming the file on any failure; an existing checkpoint stays intact.
// With `staged`, the checkpoint is written and flushed beside its name and staged there, to
// be put in place with the run's other files.
void write_checkpoint(const std::string& path, const Checkpoint& checkpoint, StagedFiles* staged = nullptr);

// Throws InputError naming the file and what is wrong (not a checkpoint, other format
// version, truncated, checksum mismatch).
Checkpoint read_checkpoint(const std::string& path);

}  // namespace fractal
