// Giving memory back: a vector's whole storage (free_storage), or the pages of an unused
// part of an array (release_pages_after), so that they stop counting in the resident memory.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <sys/mman.h>
#include <unistd.h>

namespace fractal {

// Frees v's storage. Not `v = {}`: that assigns an empty initializer list, which empties
// the vector and keeps its capacity (and every page it touched).
template <class T, class Allocator>
void free_storage(std::vector<T, Allocator>& v) {
  std::vector<T, Allocator>().swap(v);
}

// The pages of [from, to) become zero pages when touched again. For trivially copyable
// elements beyond a vector's size only.
inline void release_pages_after(const void* from, const void* to) {
  const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
  const std::uintptr_t begin = (reinterpret_cast<std::uintptr_t>(from) + page - 1) / page * page;
  const std::uintptr_t end = reinterpret_cast<std::uintptr_t>(to) / page * page;
  // MADV_DONTNEED on private anonymous memory frees the pages at once; a failure (not
  // such memory) leaves them resident, which costs memory, not correctness.
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_DONTNEED);
}

}  // namespace fractal
