// A flat binary archive for checkpoints: values and vectors of plain types in native byte
// order (standard-layout structs of numbers; Eigen's fixed-size vectors are arrays of
// doubles in such a struct, copied bytewise). The reader checks every length against what is left, so a truncated or
// corrupted file is an error, never an out-of-bounds read.
#pragma once

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <functional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

namespace fractal {

// Thrown for an archive that does not hold what its reader expects.
struct ArchiveError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Into bytes(), or into a sink that takes each piece in order and keeps none of it (a
// checkpoint file written as the state is saved; or nothing, to count the bytes first).
class ArchiveWriter {
 public:
  using Sink = std::function<void(const char* data, std::size_t size)>;
  ArchiveWriter() = default;
  explicit ArchiveWriter(Sink sink) : sink_(std::move(sink)) {}
  // A writer that only counts (size()).
  static ArchiveWriter counter() {
    return ArchiveWriter([](const char*, std::size_t) {});
  }

  template <class T>
  void value(const T& v) {
    static_assert(std::is_standard_layout_v<T>);
    put(reinterpret_cast<const char*>(&v), sizeof v);
  }
  template <class T>
  void vector(const std::vector<T>& v) {
    static_assert(std::is_standard_layout_v<T>);
    value<std::uint64_t>(v.size());
    if (!v.empty()) put(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  void string(std::string_view s) {
    value<std::uint64_t>(s.size());
    raw(s);
  }
  // Bytes as they are, with no length before them.
  void raw(std::string_view s) { put(s.data(), s.size()); }
  // What was written (empty with a sink).
  const std::string& bytes() const { return bytes_; }
  std::uint64_t size() const { return size_; }

 private:
  void put(const char* data, std::size_t size) {
    size_ += size;
    if (sink_) {
      sink_(data, size);
    } else {
      bytes_.append(data, size);
    }
  }
  Sink sink_;
  std::string bytes_;
  std::uint64_t size_ = 0;
};

// Reads what ArchiveWriter wrote: from bytes in memory, or from a file as it parses (a
// checkpoint's state read straight into the engine, with no copy of it in memory).
class ArchiveReader {
 public:
  explicit ArchiveReader(std::string_view bytes) : bytes_(bytes), size_(bytes.size()) {}
  // The next `size` bytes of `file` (read through its own buffer).
  ArchiveReader(std::FILE* file, std::uint64_t size) : file_(file), size_(size) {}
  template <class T>
  T value() {
    static_assert(std::is_standard_layout_v<T>);
    if constexpr (std::is_same_v<T, bool>) {
      // A byte other than 0 or 1 is no bool (reading it as one is undefined behaviour).
      const auto byte = value<std::uint8_t>();
      if (byte > 1) throw ArchiveError("malformed flag");
      return byte == 1;
    } else {
      T v;
      read(static_cast<void*>(&v), sizeof v);
      return v;
    }
  }
  template <class T>
  void value(T& v) { v = value<T>(); }
  template <class T>
  void vector(std::vector<T>& v) {
    static_assert(std::is_standard_layout_v<T>);
    const auto count = value<std::uint64_t>();
    if (count > bytes_left() / sizeof(T)) throw ArchiveError("truncated (a vector runs past the end)");
    v.resize(count);
    if (count != 0) read(static_cast<void*>(v.data()), count * sizeof(T));
  }
  std::string string() {
    const auto count = value<std::uint64_t>();
    if (count > bytes_left()) throw ArchiveError("truncated (a string runs past the end)");
    std::string s(count, '\0');
    read(s.data(), count);
    return s;
  }
  bool at_end() const { return offset_ == size_; }
  std::uint64_t bytes_left() const { return size_ - offset_; }
  // Passes over n bytes.
  void skip(std::uint64_t n) {
    if (n > size_ - offset_) throw ArchiveError("truncated");
    if (file_ != nullptr && n != 0 && std::fseek(file_, static_cast<long>(n), SEEK_CUR) != 0) throw ArchiveError("cannot seek");
    offset_ += n;
  }

 private:
  void read(void* into, std::uint64_t n) {
    if (n > size_ - offset_) throw ArchiveError("truncated");
    if (n == 0) return;
    if (file_ == nullptr) {
      std::memcpy(into, bytes_.data() + offset_, n);
    } else if (std::fread(into, 1, n, file_) != n) {
      throw ArchiveError("truncated (the file ended early)");
    }
    offset_ += n;
  }
  std::string_view bytes_;
  std::FILE* file_ = nullptr;
  std::uint64_t size_ = 0;
  std::uint64_t offset_ = 0;
};

}  // namespace fractal
