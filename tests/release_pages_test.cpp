// Giving memory back: free_storage() frees a vector's storage (where `v = {}` keeps it), and
// release_pages_after() turns the unused tail of an array into zero pages.
#include "fractal/release_pages.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <vector>

#include <sys/mman.h>
#include <unistd.h>

namespace fractal {
namespace {

TEST(FreeStorage, LeavesNoCapacity) {
  std::vector<double> v(100000, 1.0);
  v = {};  // the pitfall: an empty initializer list, the capacity stays
  EXPECT_GE(v.capacity(), 100000u);
  free_storage(v);
  EXPECT_EQ(v.capacity(), 0u);
}

// Pages of the released range are no longer resident (mincore); the kept part still is.
TEST(ReleasePagesAfter, DropsTheTailPagesOnly) {
  const std::size_t page = static_cast<std::size_t>(sysconf(_SC_PAGESIZE));
  const std::size_t pages = 64;
  void* block = mmap(nullptr, pages * page, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
  ASSERT_NE(block, MAP_FAILED);
  auto* bytes = static_cast<unsigned char*>(block);
  for (std::size_t i = 0; i < pages * page; ++i) bytes[i] = 7;
  // Keep 10.5 pages: the 11th page, partly in use, must stay.
  release_pages_after(bytes + 10 * page + page / 2, bytes + pages * page);
  std::vector<unsigned char> resident(pages);
  ASSERT_EQ(mincore(block, pages * page, resident.data()), 0);
  for (std::size_t p = 0; p < pages; ++p) EXPECT_EQ(resident[p] & 1, p <= 10 ? 1 : 0) << "page " << p;
  EXPECT_EQ(bytes[10 * page + page / 2 - 1], 7);
  EXPECT_EQ(bytes[20 * page], 0);  // a released page reads as zero
  munmap(block, pages * page);
}

}  // namespace
}  // namespace fractal
