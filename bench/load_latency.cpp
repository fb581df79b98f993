// Latency of a dependent load against the working set: a chase through a random cycle of
// 64-byte lines, one line's first word naming the next, so that every load waits for the
// one before (what an event of the gas does when it reads a random cell at N = 10^6). One
// line on stdout per size: MB, ns per load. The cycle comes from a fixed seed.
//
//   load_latency [MB ...]      default 1 3 15 61 244
//
// A benchmark, not a test: on a shared VM repeat it.
#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <exception>
#include <numeric>
#include <random>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace {

constexpr std::size_t kWordsPerLine = 8;
constexpr std::uint64_t kLoads = 20'000'000;

double nanoseconds_per_load(std::size_t megabytes) {
  const std::size_t lines = std::max<std::size_t>(2, (megabytes << 20) / (kWordsPerLine * sizeof(std::uint64_t)));
  std::vector<std::size_t> order(lines);
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::shuffle(order.begin(), order.end(), std::mt19937_64(1));
  std::vector<std::uint64_t> words(lines * kWordsPerLine, 0);
  for (std::size_t k = 0; k < lines; ++k) words[order[k] * kWordsPerLine] = order[(k + 1) % lines] * kWordsPerLine;
  std::uint64_t at = 0;
  const auto start = std::chrono::steady_clock::now();
  for (std::uint64_t k = 0; k < kLoads; ++k) at = words[at];
  const std::chrono::duration<double, std::nano> took = std::chrono::steady_clock::now() - start;
  if (at == UINT64_MAX) std::puts("");  // keeps the chase from being optimized away
  return took.count() / static_cast<double>(kLoads);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::vector<std::size_t> sizes;
    for (int k = 1; k < argc; ++k) {
      std::size_t mb = 0;
      const std::string_view text(argv[k]);
      const auto [end, error] = std::from_chars(text.data(), text.data() + text.size(), mb);
      if (error != std::errc() || end != text.data() + text.size() || mb < 1 || mb > (std::size_t{1} << 20)) {
        throw std::invalid_argument("size '" + std::string(text) + "' is not a whole number of megabytes from 1 to 2^20");
      }
      sizes.push_back(mb);
    }
    if (sizes.empty()) sizes = {1, 3, 15, 61, 244};
    for (const std::size_t mb : sizes) std::printf("%zu MB: %.1f ns per dependent load\n", mb, nanoseconds_per_load(mb));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "load_latency: %s (usage: load_latency [MB ...])\n", e.what());
    return 2;
  }
  return 0;
}
