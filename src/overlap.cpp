// Counting sort of particles into cells of side >= 1, then a scan of the 3x3 neighbourhood.
#include "fractal/overlap.hpp"

#include <algorithm>
#include <cmath>

namespace fractal {

std::optional<Overlap> find_overlap(const ParticleState& state,
                                    const std::vector<std::uint32_t>* cluster_of, double tolerance) {
  const std::size_t n = state.size();
  const double box = state.box_size;
  // Fewer than 3 cells per side would make the 3x3 neighbourhood repeat cells: use one.
  double side = std::floor(std::min(box, std::sqrt(static_cast<double>(n))));
  if (side < 3.0) side = 1.0;
  const auto g = static_cast<long>(side);
  const double cell = box / side;
  std::vector<std::uint32_t> cell_of(n), order(n);
  std::vector<std::uint32_t> start(static_cast<std::size_t>(g * g) + 1, 0);
  for (std::uint32_t i = 0; i < n; ++i) {
    const Vec2 p = wrap(state.position[i], box);
    const long cx = std::min(g - 1, static_cast<long>(p.x() / cell));
    const long cy = std::min(g - 1, static_cast<long>(p.y() / cell));
    cell_of[i] = static_cast<std::uint32_t>(cy * g + cx);
    ++start[cell_of[i] + 1];
  }
  for (std::size_t k = 0; k + 1 < start.size(); ++k) start[k + 1] += start[k];
  std::vector<std::uint32_t> fill(start.begin(), start.end() - 1);
  for (std::uint32_t i = 0; i < n; ++i) order[fill[cell_of[i]]++] = i;

  std::optional<Overlap> first;
  const long reach = g == 1 ? 0 : 1;
  for (std::uint32_t i = 0; i < n; ++i) {
    const long cx = cell_of[i] % g, cy = cell_of[i] / g;
    for (long dy = -reach; dy <= reach; ++dy) {
      for (long dx = -reach; dx <= reach; ++dx) {
        const long k = ((cy + dy + g) % g) * g + (cx + dx + g) % g;
        for (std::uint32_t s = start[k]; s < start[k + 1]; ++s) {
          const std::uint32_t j = order[s];
          if (j <= i) continue;
          if (cluster_of != nullptr && (*cluster_of)[i] == (*cluster_of)[j]) continue;
          const double distance = minimum_image(Vec2(state.position[j] - state.position[i]), box).norm();
          if (distance < 1.0 - tolerance && (!first || i < first->i || (i == first->i && j < first->j))) {
            first = Overlap{i, j, distance};
          }
        }
      }
    }
  }
  return first;
}

}  // namespace fractal
