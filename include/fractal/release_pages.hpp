// Gives the whole pages of an unused part of an array back to the system, so that a
// vector's capacity that is no longer needed stops counting in the resident memory (its
// contents there become zero pages when touched again). For trivially copyable elements
// beyond a vector's size only.
#pragma once

#include <cstddef>
#include <cstdint>

#include <sys/mman.h>
#include <unistd.h>

namespace fractal {

inline void release_pages_after(const void* from, const void* to) {
  const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
  const std::uintptr_t begin = (reinterpret_cast<std::uintptr_t>(from) + page - 1) / page * page;
  const std::uintptr_t end = reinterpret_cast<std::uintptr_t>(to) / page * page;
  // MADV_DONTNEED on private anonymous memory frees the pages at once; a failure (not
  // such memory) leaves them resident, which costs memory, not correctness.
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

}  // namespace fractal
