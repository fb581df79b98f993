// Checkpoint framing: "FRACTALEDCKPT\0\0\0" | u32 format | u64 payload bytes | payload | u64 XXH3-64.
#include "fractal/checkpoint.hpp"

#include <fcntl.h>
#include <unistd.h>
#include <xxhash.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>

#include "fractal/archive.hpp"
#include "fractal/output_files.hpp"
#include "fractal/initial_state.hpp"

namespace fractal {

namespace {

constexpr char kMagic[16] = {'F', 'R', 'A', 'C', 'T', 'A', 'L', 'E', 'D', 'C', 'K', 'P', 'T', 0, 0, 0};
constexpr std::uint32_t kFormat = 1;

void write_all(int fd, const char* data, std::size_t size, const std::string& path) {
  while (size > 0) {
    const ssize_t written = ::write(fd, data, size);
    if (written < 0) {
      if (errno == EINTR) continue;
      throw InputError(path + ": cannot write checkpoint: " + std::strerror(errno));
    }
    data += written;
    size -= static_cast<std::size_t>(written);
  }
}

}  // namespace

void write_checkpoint(const std::string& path, const Checkpoint& checkpoint, StagedFiles* staged) {
  ArchiveWriter payload;
  payload.string(checkpoint.context);
  payload.string(checkpoint.state);
  payload.string(checkpoint.extra);
  const std::string& body = payload.bytes();
  const std::uint64_t length = body.size();
  const std::uint64_t checksum = XXH3_64bits(body.data(), body.size());

  const std::string temporary = temporary_path(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) throw InputError(path + ": cannot create checkpoint: " + std::strerror(errno));
  try {
    write_all(fd, kMagic, sizeof kMagic, path);
    write_all(fd, reinterpret_cast<const char*>(&kFormat), sizeof kFormat, path);
    write_all(fd, reinterpret_cast<const char*>(&length), sizeof length, path);
    write_all(fd, body.data(), body.size(), path);
    write_all(fd, reinterpret_cast<const char*>(&checksum), sizeof checksum, path);
    if (::fsync(fd) != 0) throw InputError(path + ": cannot flush checkpoint: " + std::strerror(errno));
  } catch (...) {
    ::close(fd);
    ::unlink(temporary.c_str());
    throw;
  }
  ::close(fd);
  if (staged != nullptr) {
    staged->adopt(path);
    return;
  }
  if (::rename(temporary.c_str(), path.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    ::unlink(temporary.c_str());
    throw InputError(path + ": cannot rename checkpoint into place: " + reason);
  }
}

Checkpoint read_checkpoint(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open checkpoint");
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::size_t header = sizeof kMagic + sizeof kFormat + sizeof(std::uint64_t);
  if (bytes.size() < sizeof kMagic || std::memcmp(bytes.data(), kMagic, sizeof kMagic) != 0)
    throw InputError(path + ": not a fractal-ed checkpoint");
  if (bytes.size() < header + sizeof(std::uint64_t)) throw InputError(path + ": checkpoint is truncated");
  std::uint32_t format;
  std::uint64_t length, checksum;
  std::memcpy(&format, bytes.data() + sizeof kMagic, sizeof format);
  std::memcpy(&length, bytes.data() + sizeof kMagic + sizeof format, sizeof length);
  if (format != kFormat)
    throw InputError(path + ": checkpoint format " + std::to_string(format) + ", this version reads format " +
                     std::to_string(kFormat));
  if (length != bytes.size() - header - sizeof checksum)
    throw InputError(path + ": checkpoint is truncated or has trailing bytes");
  std::memcpy(&checksum, bytes.data() + header + length, sizeof checksum);
  const std::string_view body(bytes.data() + header, length);
  if (XXH3_64bits(body.data(), body.size()) != checksum)
    throw InputError(path + ": checkpoint checksum mismatch (the file is corrupted)");
  try {
    ArchiveReader reader(body);
    Checkpoint c;
    c.context = reader.string();
    c.state = reader.string();
    c.extra = reader.string();
    if (!reader.at_end()) throw ArchiveError("trailing bytes");
    return c;
  } catch (const ArchiveError& e) {
    throw InputError(path + ": malformed checkpoint: " + e.what());
  }
}

}  // namespace fractal
