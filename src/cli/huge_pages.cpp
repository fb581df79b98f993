#include "huge_pages.hpp"

#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>

// Why: this VM charges about 10 µs for the first touch of each 4 KiB page, and a run at
// N = 10^6 first-touches about 1 GB (each phase frees its arrays and the next maps its own):
// 260 000-290 000 faults. In huge pages a run takes 30 000-40 000, and paired runs were 2-6 %
// faster (single N = 10^6 rows 4-9 %) for 2-11 MB more peak memory (bench/RESULTS.md,
// twentieth session).

namespace fractal::cli {

namespace {
constexpr std::string_view kTunable = "glibc.malloc.hugetlb";
}  // namespace

void restart_with_huge_pages(char** argv) {
  if (const char* choice = std::getenv("FRACTAL_HUGE_PAGES")) {
    const std::string_view value(choice);
    if (value == "0") return;
    if (value != "1" && !value.empty()) {
      throw std::invalid_argument("FRACTAL_HUGE_PAGES must be 0 (4 KiB pages) or 1 (huge pages, the default), not '" +
                                  std::string(value) + "'");
    }
  }
  // Under valgrind (its preloads in LD_PRELOAD) the restarted program would run outside it,
  // unprofiled: stay.
  if (const char* preload = std::getenv("LD_PRELOAD"); preload != nullptr && std::strstr(preload, "vgpreload")) return;
  const char* given = std::getenv("GLIBC_TUNABLES");
  const std::optional<std::string> before = given != nullptr ? std::optional<std::string>(given) : std::nullopt;
  if (before && before->find(kTunable) != std::string::npos) return;
  const std::string tunables = (before && !before->empty() ? *before + ":" : std::string()) + std::string(kTunable) + "=1";
  if (setenv("GLIBC_TUNABLES", tunables.c_str(), 1) != 0) return;
  execv("/proc/self/exe", argv);
  // Not restarted (no /proc, say): on in 4 KiB pages, the environment as it was.
  if (before) {
    setenv("GLIBC_TUNABLES", before->c_str(), 1);
  } else {
    unsetenv("GLIBC_TUNABLES");
  }
}

bool huge_pages_requested() {
  const char* given = std::getenv("GLIBC_TUNABLES");
  if (given == nullptr) return false;
  const std::string_view tunables(given);
  // The last setting wins, as glibc reads them.
  const std::size_t at = tunables.rfind(std::string(kTunable) + "=");
  if (at == std::string_view::npos) return false;
  std::string_view value = tunables.substr(at + kTunable.size() + 1);
  value = value.substr(0, value.find(':'));
  return value == "1" || value == "2";
}

}  // namespace fractal::cli
