// Checkpoint framing: "FRACTALEDCKPT\0\0\0" | u32 format | u64 payload bytes | payload | u64 XXH3-64.
#include "fractal/checkpoint.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <new>
#include <stdexcept>
#include <vector>

#include "fractal/archive.hpp"
#include "fractal/output_files.hpp"
#include "fractal/initial_state.hpp"

namespace fractal {

namespace {

constexpr char kMagic[16] = {'F', 'R', 'A', 'C', 'T', 'A', 'L', 'E', 'D', 'C', 'K', 'P', 'T', 0, 0, 0};
constexpr std::uint32_t kFormat = 1;
constexpr std::size_t kBufferBytes = std::size_t{1} << 20;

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
  write_checkpoint(path, checkpoint.context, [&](ArchiveWriter& out) { out.raw(checkpoint.state); }, checkpoint.extra, staged);
}

void write_checkpoint(const std::string& path, std::string_view context, const std::function<void(ArchiveWriter&)>& save_state,
                      std::string_view extra, StagedFiles* staged) {
  ArchiveWriter count = ArchiveWriter::counter();
  save_state(count);
  const std::uint64_t state_size = count.size();
  // The payload: context, state and extra, each as ArchiveWriter::string() writes it.
  const std::uint64_t length = 3 * sizeof(std::uint64_t) + context.size() + state_size + extra.size();

  const std::string temporary = temporary_path(path);
  const int fd = ::open(temporary.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0) throw InputError(path + ": cannot create checkpoint: " + std::strerror(errno));
  XXH3_state_t* hash = XXH3_createState();
  try {
    if (hash == nullptr) throw std::bad_alloc();
    write_all(fd, kMagic, sizeof kMagic, path);
    write_all(fd, reinterpret_cast<const char*>(&kFormat), sizeof kFormat, path);
    write_all(fd, reinterpret_cast<const char*>(&length), sizeof length, path);
    // The payload through a buffer of 1 MiB, hashed as it goes.
    XXH3_64bits_reset(hash);
    std::string buffer;
    buffer.reserve(kBufferBytes);
    const auto flush = [&] {
      write_all(fd, buffer.data(), buffer.size(), path);
      buffer.clear();
    };
    ArchiveWriter payload([&](const char* data, std::size_t size) {
      XXH3_64bits_update(hash, data, size);
      if (buffer.size() + size > kBufferBytes) flush();
      if (size >= kBufferBytes) {
        write_all(fd, data, size, path);
      } else {
        buffer.append(data, size);
      }
    });
    payload.string(context);
    payload.value(state_size);
    save_state(payload);
    payload.string(extra);
    flush();
    if (payload.size() != length) throw std::logic_error("checkpoint: the state's bytes changed between their count and their write");
    const std::uint64_t checksum = XXH3_64bits_digest(hash);
    write_all(fd, reinterpret_cast<const char*>(&checksum), sizeof checksum, path);
    if (::fsync(fd) != 0) throw InputError(path + ": cannot flush checkpoint: " + std::strerror(errno));
  } catch (...) {
    XXH3_freeState(hash);
    ::close(fd);
    ::unlink(temporary.c_str());
    throw;
  }
  XXH3_freeState(hash);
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

namespace {

// A checkpoint file open for reading (closed when it goes out of scope).
struct OpenFile {
  explicit OpenFile(const std::string& path) : file(std::fopen(path.c_str(), "rb")) {
    if (file != nullptr) std::setvbuf(file, nullptr, _IOFBF, kBufferBytes);
  }
  ~OpenFile() {
    if (file != nullptr) std::fclose(file);
  }
  OpenFile(const OpenFile&) = delete;
  OpenFile& operator=(const OpenFile&) = delete;
  // Its size in bytes (0 for what is no regular file: a directory reads as nothing).
  std::uint64_t size() const {
    struct stat st {};
    if (::fstat(::fileno(file), &st) != 0 || !S_ISREG(st.st_mode)) return 0;
    return static_cast<std::uint64_t>(st.st_size);
  }
  bool read(void* into, std::size_t n) { return std::fread(into, 1, n, file) == n; }
  std::FILE* file;
};

}  // namespace

Checkpoint read_checkpoint(const std::string& path, bool with_state) {
  OpenFile in(path);
  if (in.file == nullptr) throw InputError(path + ": cannot open checkpoint");
  const std::uint64_t size = in.size();
  const std::size_t header = sizeof kMagic + sizeof kFormat + sizeof(std::uint64_t);
  char magic[sizeof kMagic];
  if (size < sizeof kMagic || !in.read(magic, sizeof magic) || std::memcmp(magic, kMagic, sizeof kMagic) != 0)
    throw InputError(path + ": not a fractal-ed checkpoint");
  std::uint32_t format;
  std::uint64_t length, checksum;
  if (size < header + sizeof checksum || !in.read(&format, sizeof format) || !in.read(&length, sizeof length))
    throw InputError(path + ": checkpoint is truncated");
  if (format != kFormat)
    throw InputError(path + ": checkpoint format " + std::to_string(format) + ", this version reads format " +
                     std::to_string(kFormat));
  if (length != size - header - sizeof checksum) throw InputError(path + ": checkpoint is truncated or has trailing bytes");
  // The checksum over the payload first, read in pieces (a state of hundreds of MB is not
  // held twice), then the payload parsed.
  {
    XXH3_state_t* hash = XXH3_createState();
    if (hash == nullptr) throw std::bad_alloc();
    XXH3_64bits_reset(hash);
    std::vector<char> piece(kBufferBytes);
    bool whole = true;
    for (std::uint64_t left = length; left > 0 && whole;) {
      const std::size_t n = static_cast<std::size_t>(std::min<std::uint64_t>(left, piece.size()));
      whole = in.read(piece.data(), n);
      XXH3_64bits_update(hash, piece.data(), n);
      left -= n;
    }
    const std::uint64_t computed = XXH3_64bits_digest(hash);
    XXH3_freeState(hash);
    if (!whole || !in.read(&checksum, sizeof checksum)) throw InputError(path + ": checkpoint is truncated");
    if (computed != checksum) throw InputError(path + ": checkpoint checksum mismatch (the file is corrupted)");
  }
  try {
    if (std::fseek(in.file, static_cast<long>(header), SEEK_SET) != 0) throw ArchiveError("cannot seek");
    ArchiveReader reader(in.file, length);
    Checkpoint c;
    c.context = reader.string();
    if (with_state) {
      c.state = reader.string();
    } else {
      c.state_size = reader.value<std::uint64_t>();
      if (c.state_size > reader.bytes_left()) throw ArchiveError("truncated (the state runs past the end)");
      c.state_offset = header + length - reader.bytes_left();
      reader.skip(c.state_size);
    }
    c.extra = reader.string();
    if (!reader.at_end()) throw ArchiveError("trailing bytes");
    return c;
  } catch (const ArchiveError& e) {
    throw InputError(path + ": malformed checkpoint: " + e.what());
  }
}

void load_checkpoint_state(const std::string& path, const Checkpoint& checkpoint, const std::function<void(ArchiveReader&)>& load) {
  if (checkpoint.state_offset == 0) {  // read with its state: from memory
    ArchiveReader reader(checkpoint.state);
    load(reader);
    return;
  }
  OpenFile in(path);
  if (in.file == nullptr) throw InputError(path + ": cannot open checkpoint");
  if (in.size() < checkpoint.state_offset + checkpoint.state_size ||
      std::fseek(in.file, static_cast<long>(checkpoint.state_offset), SEEK_SET) != 0)
    throw InputError(path + ": checkpoint changed while it was read");
  ArchiveReader reader(in.file, checkpoint.state_size);
  load(reader);
}

}  // namespace fractal
