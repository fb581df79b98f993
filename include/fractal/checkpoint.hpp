// Checkpoint files: the saved engine state plus the run's context (its parameters, as JSON
// text), framed by a magic string, a format version, the payload length and an XXH3-64
// checksum of the payload. Written to a temporary file, fsync'ed and renamed, so a
// checkpoint on disk is always complete; a truncated or altered one is rejected.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <string_view>

namespace fractal {

class ArchiveReader;
class ArchiveWriter;
class StagedFiles;

struct Checkpoint {
  std::string context;  // JSON written by the command line
  std::string state;    // Simulation::save() (empty where read_checkpoint() left it in the file)
  std::string extra;    // phase data of the command line (the elastic phase's particle order)
  // Where read_checkpoint(path, false) left the state: its offset in the file and its size.
  std::uint64_t state_offset = 0, state_size = 0;
};

// Throws InputError naming the file on any failure; an existing checkpoint stays intact.
// With `staged`, the checkpoint is written and flushed beside its name and staged there, to
// be put in place with the run's other files.
void write_checkpoint(const std::string& path, const Checkpoint& checkpoint, StagedFiles* staged = nullptr);
// The same file, its state written by `save_state` (Simulation::save(ArchiveWriter&), ...)
// straight into it: called twice, once to count the state's bytes and once to write them,
// so that no copy of the state is held in memory (at N = 10^6 a checkpoint of the
// aggregation holds 200 MB, and a run that made it in memory peaked at 859 MB).
void write_checkpoint(const std::string& path, std::string_view context, const std::function<void(ArchiveWriter&)>& save_state,
                      std::string_view extra, StagedFiles* staged = nullptr);

// Throws InputError naming the file and what is wrong (not a checkpoint, other format
// version, truncated, checksum mismatch). The whole file is checked against its checksum
// first, read in pieces. Without `with_state` the state stays in the file, for
// load_checkpoint_state() (a resume loads it straight into the engine: a copy in memory
// beside the engine doubled a resumed run's memory).
Checkpoint read_checkpoint(const std::string& path, bool with_state = true);
// Calls `load` with a reader over the state that read_checkpoint(path, false) left in the
// file, read as it is parsed. Throws InputError naming the file where it cannot be read
// (ArchiveError from `load` passes through).
void load_checkpoint_state(const std::string& path, const Checkpoint& checkpoint, const std::function<void(ArchiveReader&)>& load);

}  // namespace fractal
