// Buffered CSV writers with exact (round-trip) number formatting and atomic replacement.
#include "fractal/output_files.hpp"

#include <fcntl.h>
#include <signal.h>
#include <tbb/parallel_for.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string_view>
#include <system_error>
#include <vector>

#include "fractal/initial_state.hpp"

namespace fractal {

namespace fs = std::filesystem;

constexpr std::size_t kWriteBuffer = std::size_t{1} << 20;
// Per-particle files are formatted in blocks of this many rows, a wave of blocks at a time
// on the task pool, and written in order: the same bytes as one row after another.
constexpr std::size_t kRowsPerBlock = 4096;
constexpr std::size_t kBlocksPerWave = 16;  // about 6 MB of text at most

std::string temporary_path(const std::string& path) {
  return path + std::string(kTemporaryMark) + std::to_string(::getpid());
}

std::vector<std::string> leftover_temporaries(const std::string& directory) {
  std::vector<std::string> found;
  std::error_code ec;
  for (fs::directory_iterator it(directory, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    const std::size_t mark = name.rfind(kTemporaryMark);
    if (mark == std::string::npos || mark == 0) continue;
    const std::string_view digits = std::string_view(name).substr(mark + kTemporaryMark.size());
    long pid = 0;
    const auto [end_of_digits, parse_error] = std::from_chars(digits.data(), digits.data() + digits.size(), pid);
    if (digits.empty() || parse_error != std::errc() || end_of_digits != digits.data() + digits.size() || pid <= 0 ||
        digits.front() == '0' || pid == ::getpid() || pid > std::numeric_limits<pid_t>::max())
      continue;
    std::error_code file_ec;
    if (!it->is_regular_file(file_ec)) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno != ESRCH) continue;  // running (or not ours to ask)
    found.push_back(it->path().string());
  }
  std::sort(found.begin(), found.end());
  return found;
}

void check_directory_path(const std::string& directory) {
  std::error_code ec;
  if (fs::exists(directory, ec) && !fs::is_directory(directory, ec))
    throw InputError("--out " + directory + ": exists and is not a directory");
}

void ensure_output_directory(const std::string& directory) {
  check_directory_path(directory);
  std::error_code ec;
  fs::create_directories(directory, ec);
  if (ec) throw InputError("--out " + directory + ": cannot create directory: " + ec.message());
  if (::access(directory.c_str(), W_OK | X_OK) != 0)
    throw InputError("--out " + directory + ": directory is not writable");
}

void check_writable(const std::string& label, const std::string& path) {
  std::error_code ec;
  if (fs::is_directory(path, ec)) throw InputError(label + " " + path + ": is a directory");
  // The temporary that write_atomically() and write_checkpoint() would create, made and removed.
  const std::string temporary = temporary_path(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) throw InputError(label + " " + path + ": cannot be written: " + std::strerror(errno));
  ::close(fd);
  ::unlink(temporary.c_str());
}

namespace {

// Writes path's temporary through `write`; throws InputError (the temporary removed) on failure.
void write_temporary(const std::string& path, const std::function<void(std::ostream&)>& write) {
  const std::string temporary = temporary_path(path);
  // A 1 MiB buffer instead of the stream's 8 KiB: an N = 10^6 initial.csv (80 MB) took
  // 16 000 write calls, each a trap into this VM's kernel (bench/RESULTS.md).
  std::vector<char> buffer(kWriteBuffer);
  std::ofstream out;
  out.rdbuf()->pubsetbuf(buffer.data(), static_cast<std::streamsize>(buffer.size()));
  out.open(temporary, std::ios::binary | std::ios::trunc);
  if (!out) throw InputError(path + ": cannot open for writing");
  try {
    write(out);
  } catch (...) {  // (a writer that throws leaves no temporary either)
    out.close();
    std::remove(temporary.c_str());
    throw;
  }
  out.flush();
  if (!out) {
    std::remove(temporary.c_str());
    throw InputError(path + ": write failed (disk full?)");
  }
}

// Renames path's temporary over path; throws InputError (the temporary removed) on failure.
void rename_into_place(const std::string& path) {
  const std::string temporary = temporary_path(path);
  std::error_code ec;
  fs::rename(temporary, path, ec);
  if (ec) {
    std::remove(temporary.c_str());
    throw InputError(path + ": cannot rename into place: " + ec.message());
  }
}

}  // namespace

void write_atomically(const std::string& path, const std::function<void(std::ostream&)>& write) {
  write_temporary(path, write);
  rename_into_place(path);
}

StagedFiles::~StagedFiles() { discard(); }

void StagedFiles::discard() {
  for (const std::string& path : paths_) std::remove(temporary_path(path).c_str());
  paths_.clear();
}

void StagedFiles::write(const std::string& path, const std::function<void(std::ostream&)>& write) {
  write_temporary(path, write);
  adopt(path);
}

void StagedFiles::adopt(const std::string& path) {
  if (std::find(paths_.begin(), paths_.end(), path) == paths_.end()) paths_.push_back(path);
}

void StagedFiles::commit() {
  while (!paths_.empty()) {
    const std::string path = paths_.front();
    paths_.erase(paths_.begin());
    rename_into_place(path);
  }
}

std::string format_double(double value) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, value);
  return std::string(buffer, result.ptr);
}

namespace {

// Appends fields to a line buffer without iostream formatting.
class Row {
 public:
  explicit Row(char separator = ',') : separator_(separator) {}
  Row& add(std::string_view text) {
    sep();
    const std::size_t count = std::min(text.size(), sizeof buf_ - len_);
    text.copy(buf_ + len_, count);
    len_ += count;
    return *this;
  }
  Row& add(double v) {
    sep();
    const auto r = std::to_chars(buf_ + len_, buf_ + sizeof buf_, v);
    len_ = static_cast<std::size_t>(r.ptr - buf_);
    return *this;
  }
  Row& add(std::uint64_t v) {
    sep();
    const auto r = std::to_chars(buf_ + len_, buf_ + sizeof buf_, v);
    len_ = static_cast<std::size_t>(r.ptr - buf_);
    return *this;
  }
  void write(std::ostream& out) {
    end_line();
    out.write(buf_, static_cast<std::streamsize>(len_));
    len_ = 0;
  }
  void append_to(std::string& text) {
    end_line();
    text.append(buf_, len_);
    len_ = 0;
  }

 private:
  void end_line() {
    if (len_ >= sizeof buf_) len_ = sizeof buf_ - 1;
    buf_[len_++] = '\n';
  }
  void sep() {
    if (len_ > 0 && len_ < sizeof buf_) buf_[len_++] = separator_;
  }
  char separator_;
  char buf_[256];
  std::size_t len_ = 0;
};

// Writes rows 0 .. count-1, row i filled by fill(row, i), formatting blocks of rows in
// parallel (with the large buffer, an N = 10^6 initial.csv went from 0.30 to 0.23 s).
template <class Fill>
void write_rows(std::ostream& out, std::size_t count, char separator, const Fill& fill) {
  const std::size_t blocks = (count + kRowsPerBlock - 1) / kRowsPerBlock;
  std::vector<std::string> text(std::min(blocks, kBlocksPerWave));
  for (std::size_t wave = 0; wave < blocks; wave += kBlocksPerWave) {
    const std::size_t in_wave = std::min(kBlocksPerWave, blocks - wave);
    tbb::parallel_for(std::size_t{0}, in_wave, [&](std::size_t k) {
      Row row(separator);
      std::string& t = text[k];
      t.clear();
      const std::size_t first = (wave + k) * kRowsPerBlock, last = std::min(count, first + kRowsPerBlock);
      for (std::size_t i = first; i < last; ++i) {
        fill(row, i);
        row.append_to(t);
      }
    });
    for (std::size_t k = 0; k < in_wave; ++k) out.write(text[k].data(), static_cast<std::streamsize>(text[k].size()));
  }
}

}  // namespace

void write_particles_csv(std::ostream& out, const ParticleState& s) {
  out << "id,x,y,vx,vy\n";
  write_rows(out, s.size(), ',', [&](Row& row, std::size_t i) {
    row.add(std::uint64_t{i}).add(s.position[i].x()).add(s.position[i].y());
    row.add(s.velocity[i].x()).add(s.velocity[i].y());
  });
}

void write_final_csv(std::ostream& out, const ParticleState& s, const std::vector<std::uint32_t>& cluster_of) {
  out << "id,x,y,cluster\n";
  write_rows(out, s.size(), ',', [&](Row& row, std::size_t i) {
    row.add(std::uint64_t{i}).add(s.position[i].x()).add(s.position[i].y());
    row.add(std::uint64_t{cluster_of[i]});
  });
}

void write_time_series_csv(std::ostream& out, const std::vector<TimeSample>& series) {
  out << "time,clusters,mean_cluster_size,weight_average_cluster_size,kinetic_energy_per_particle\n";
  Row row;
  for (const TimeSample& t : series) {
    row.add(t.time).add(std::uint64_t{t.clusters}).add(t.mean_cluster_size).add(t.weight_average_cluster_size);
    row.add(t.kinetic_energy_per_particle).write(out);
  }
}

void write_merges_csv(std::ostream& out, const std::vector<MergeRecord>& merges) {
  out << "time,particle_i,particle_j,cluster_size\n";
  Row row;
  for (const MergeRecord& m : merges) {
    row.add(m.time).add(std::uint64_t{m.particle_i}).add(std::uint64_t{m.particle_j});
    row.add(std::uint64_t{m.cluster_size}).write(out);
  }
}

void write_snapshot_xyz(std::ostream& out, const Snapshot& snapshot) {
  const ParticleState& s = snapshot.state;
  const std::string l = format_double(s.box_size);
  out << s.size() << '\n'
      << "Lattice=\"" << l << " 0 0 0 " << l << " 0 0 0 1\" Origin=\"0 0 0\" pbc=\"T T F\" "
      << "Properties=species:S:1:pos:R:3:radius:R:1:cluster:I:1:velo:R:3 Time=" << format_double(snapshot.time)
      << " clusters=" << snapshot.clusters << " particles=" << s.size() << '\n';
  write_rows(out, s.size(), ' ', [&](Row& row, std::size_t i) {
    row.add("P").add(s.position[i].x()).add(s.position[i].y()).add(0.0).add(0.5);
    row.add(std::uint64_t{snapshot.cluster_of[i]}).add(s.velocity[i].x()).add(s.velocity[i].y()).add(0.0);
  });
}

void write_snapshot_csv(std::ostream& out, const Snapshot& snapshot) {
  const ParticleState& s = snapshot.state;
  out << "particle,x,y,vx,vy,cluster\n";
  write_rows(out, s.size(), ',', [&](Row& row, std::size_t i) {
    row.add(std::uint64_t{i}).add(s.position[i].x()).add(s.position[i].y());
    row.add(s.velocity[i].x()).add(s.velocity[i].y()).add(std::uint64_t{snapshot.cluster_of[i]});
  });
}

}  // namespace fractal
