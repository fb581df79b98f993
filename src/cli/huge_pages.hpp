// Transparent huge pages for the whole process: glibc's malloc backs its memory with them
// when GLIBC_TUNABLES holds glibc.malloc.hugetlb=1, which glibc reads only at start-up, so
// the program starts itself again with it set.
#pragma once

namespace fractal::cli {

// Re-executes this program (/proc/self/exe, same arguments) with glibc.malloc.hugetlb=1
// added to GLIBC_TUNABLES, and does not return when that works. Returns at once when
// FRACTAL_HUGE_PAGES=0, when GLIBC_TUNABLES already names glibc.malloc.hugetlb (the caller's
// choice, or this process is the re-executed one), under valgrind, or when the exec fails
// (the run goes on in 4 KiB pages). Throws std::invalid_argument when FRACTAL_HUGE_PAGES is
// set to anything but 0, 1 or nothing.
void restart_with_huge_pages(char** argv);

// Whether this process's GLIBC_TUNABLES asks glibc's malloc for huge pages
// (glibc.malloc.hugetlb=1, or 2 for reserved ones), as summary.json reports it.
bool huge_pages_requested();

}  // namespace fractal::cli
