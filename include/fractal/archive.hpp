// A flat binary archive for checkpoints: values and vectors of plain types in native byte
// order (standard-layout structs of numbers; Eigen's fixed-size vectors are arrays of
// doubles in such a struct, copied bytewise). The reader checks every length against what is left, so a truncated or
// corrupted file is an error, never an out-of-bounds read.
#pragma once

#include <cstdint>
#include <cstring>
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

class ArchiveWriter {
 public:
  template <class T>
  void value(const T& v) {
    static_assert(std::is_standard_layout_v<T>);
    bytes_.append(reinterpret_cast<const char*>(&v), sizeof v);
  }
  template <class T>
  void vector(const std::vector<T>& v) {
    static_assert(std::is_standard_layout_v<T>);
    value<std::uint64_t>(v.size());
    if (!v.empty()) bytes_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  void string(std::string_view s) {
    value<std::uint64_t>(s.size());
    bytes_.append(s);
  }
  const std::string& bytes() const { return bytes_; }

 private:
  std::string bytes_;
};

class ArchiveReader {
 public:
  explicit ArchiveReader(std::string_view bytes) : bytes_(bytes) {}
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
      std::memcpy(static_cast<void*>(&v), take(sizeof v), sizeof v);
      return v;
    }
  }
  template <class T>
  void value(T& v) { v = value<T>(); }
  template <class T>
  void vector(std::vector<T>& v) {
    static_assert(std::is_standard_layout_v<T>);
    const auto count = value<std::uint64_t>();
    if (count > (bytes_.size() - offset_) / sizeof(T)) throw ArchiveError("truncated (a vector runs past the end)");
    v.resize(count);
    if (count != 0) std::memcpy(static_cast<void*>(v.data()), take(count * sizeof(T)), count * sizeof(T));
  }
  std::string string() {
    const auto count = value<std::uint64_t>();
    if (count > bytes_.size() - offset_) throw ArchiveError("truncated (a string runs past the end)");
    return std::string(take(count), count);
  }
  bool at_end() const { return offset_ == bytes_.size(); }
  std::size_t bytes_left() const { return bytes_.size() - offset_; }

 private:
  const char* take(std::size_t n) {
    if (n > bytes_.size() - offset_) throw ArchiveError("truncated");
    const char* p = bytes_.data() + offset_;
    offset_ += n;
    return p;
  }
  std::string_view bytes_;
  std::size_t offset_ = 0;
};

}  // namespace fractal
