// Sorting a short list of particle indices (a sweep's movers, a tile at a time, sorted so that
// no sweep depends on the order of a cell's list). Up to 64 of them go through a bitonic
// network in AVX-512 registers, without a data-dependent branch: std::sort's comparisons of
// random indices mispredicted about every other time, and its insertion sort was 5 % of a
// dilute gas's time (bench/RESULTS.md). Longer lists, and CPUs without AVX-512, take
// std::sort. The result is the same either way (indices are plain integers).
#pragma once

#include <cstddef>
#include <cstdint>

namespace fractal {

// Sorts [first, first + n) ascending. Every index must be less than UINT32_MAX (the
// network pads with it).
void sort_indices(std::uint32_t* first, std::size_t n);

}  // namespace fractal
