// Brute-force sticking reference (see brute_force.hpp). Each step scans every pair of
// particles in different clusters over every periodic image reachable within a horizon,
// takes the first contact in the total order (time, lower cluster id, higher cluster id,
// particle of the lower cluster, particle of the higher cluster), moves everybody there,
// merges. Simplicity over speed: nothing here is clever, on purpose.
#include "reference/brute_force.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <tuple>

#include "fractal/contact_time.hpp"

namespace fractal::reference {
namespace {

struct Candidate {
  double time = kNever;  // absolute
  double tau = kNever;   // from the start of the current step
  std::uint32_t lower_cluster = 0;
  std::uint32_t higher_cluster = 0;
  std::uint32_t particle_lower = 0;   // belongs to lower_cluster
  std::uint32_t particle_higher = 0;  // belongs to higher_cluster

  bool found() const { return tau != kNever; }
};

bool precedes(const Candidate& a, const Candidate& b) {
  return std::tie(a.time, a.lower_cluster, a.higher_cluster, a.particle_lower, a.particle_higher) <
         std::tie(b.time, b.lower_cluster, b.higher_cluster, b.particle_lower, b.particle_higher);
}

}  // namespace

BruteForceResult brute_force_run(const ParticleState& initial, std::size_t max_merges,
                                 std::size_t max_empty_horizons) {
  const double box = initial.box_size;
  const std::size_t n = initial.size();
  if (!(box > 0.0) || initial.velocity.size() != n) {
    throw std::invalid_argument("brute_force_run: bad initial state");
  }

  std::vector<Vec2> position(n);
  std::vector<std::uint32_t> cluster(n);              // particle -> cluster id
  std::vector<Vec2> velocity(n);                      // cluster id -> velocity
  std::vector<std::uint32_t> mass(n, 1);              // cluster id -> particle count
  std::vector<std::vector<std::uint32_t>> members(n); // cluster id -> particles
  std::vector<std::uint32_t> alive(n);                // live cluster ids, ascending
  for (std::size_t p = 0; p < n; ++p) {
    position[p] = wrap(initial.position[p], box);
    cluster[p] = static_cast<std::uint32_t>(p);
    velocity[p] = initial.velocity[p];
    members[p] = {static_cast<std::uint32_t>(p)};
    alive[p] = static_cast<std::uint32_t>(p);
  }

  BruteForceResult result;
  double time = 0.0;
  std::size_t empty_horizons = 0;

  auto advance = [&](double dt) {
    for (std::size_t p = 0; p < n; ++p) {
      position[p] = wrap(Vec2(position[p] + velocity[cluster[p]] * dt), box);
    }
  };

  while (true) {
    if (alive.size() <= 1) {
      result.stop = BruteForceStop::one_cluster;
      break;
    }
    if (result.merges.size() >= max_merges) {
      result.stop = BruteForceStop::max_merges;
      break;
    }

    // Largest relative speed of any two clusters: the horizon lets that pair travel one
    // box length, so every pair's reachable images stay few.
    double max_relative_speed = 0.0;
    for (std::size_t a = 0; a < alive.size(); ++a) {
      for (std::size_t b = a + 1; b < alive.size(); ++b) {
        max_relative_speed =
            std::max(max_relative_speed, (velocity[alive[b]] - velocity[alive[a]]).norm());
      }
    }
    if (max_relative_speed == 0.0) {
      result.stop = BruteForceStop::no_relative_motion;
      break;
    }
    const double horizon = box / max_relative_speed;

    Candidate best;
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t j = i + 1; j < n; ++j) {
        const std::uint32_t ci = cluster[i];
        const std::uint32_t cj = cluster[j];
        if (ci == cj) continue;
        const Vec2 u = velocity[cj] - velocity[ci];
        if (u.x() == 0.0 && u.y() == 0.0) continue;
        const Vec2 r0 = minimum_image(Vec2(position[j] - position[i]), box);
        // A contact at tau <= horizon in image k has |r0 + kL| <= 1 + |u| tau.
        const double reach = 1.0 + u.norm() * horizon;
        const long kx_lo = static_cast<long>(std::ceil((-reach - r0.x()) / box));
        const long kx_hi = static_cast<long>(std::floor((reach - r0.x()) / box));
        const long ky_lo = static_cast<long>(std::ceil((-reach - r0.y()) / box));
        const long ky_hi = static_cast<long>(std::floor((reach - r0.y()) / box));
        for (long kx = kx_lo; kx <= kx_hi; ++kx) {
          for (long ky = ky_lo; ky <= ky_hi; ++ky) {
            const Vec2 r(r0.x() + static_cast<double>(kx) * box,
                         r0.y() + static_cast<double>(ky) * box);
            if (r.norm() > reach) continue;
            const double tau = contact_time(r, u);
            if (!(tau <= horizon)) continue;  // also drops kNever
            Candidate c;
            c.tau = tau;
            c.time = time + tau;
            if (ci < cj) {
              c.lower_cluster = ci;
              c.higher_cluster = cj;
              c.particle_lower = static_cast<std::uint32_t>(i);
              c.particle_higher = static_cast<std::uint32_t>(j);
            } else {
              c.lower_cluster = cj;
              c.higher_cluster = ci;
              c.particle_lower = static_cast<std::uint32_t>(j);
              c.particle_higher = static_cast<std::uint32_t>(i);
            }
            if (!best.found() || precedes(c, best) ||
                (c.time == best.time && c.lower_cluster == best.lower_cluster &&
                 c.higher_cluster == best.higher_cluster &&
                 c.particle_lower == best.particle_lower &&
                 c.particle_higher == best.particle_higher && c.tau < best.tau)) {
              best = c;
            }
          }
        }
      }
    }

    if (!best.found()) {
      advance(horizon);
      time += horizon;
      if (++empty_horizons >= max_empty_horizons) {
        result.stop = BruteForceStop::gave_up;
        break;
      }
      continue;
    }
    empty_horizons = 0;

    advance(best.tau);
    time = best.time;

    const std::uint32_t a = best.lower_cluster;
    const std::uint32_t b = best.higher_cluster;
    const std::uint32_t keep = mass[a] >= mass[b] ? a : b;  // ties: a, the lower id
    const std::uint32_t gone = keep == a ? b : a;
    const double ma = mass[a];
    const double mb = mass[b];
    velocity[keep] = (velocity[a] * ma + velocity[b] * mb) / (ma + mb);
    mass[keep] += mass[gone];
    mass[gone] = 0;
    for (std::uint32_t p : members[gone]) cluster[p] = keep;
    members[keep].insert(members[keep].end(), members[gone].begin(), members[gone].end());
    members[gone].clear();
    alive.erase(std::find(alive.begin(), alive.end(), gone));

    MergeRecord record;
    record.time = best.time;
    record.particle_i = best.particle_lower;
    record.particle_j = best.particle_higher;
    record.cluster_size = mass[keep];
    result.merges.push_back(record);
    result.contacts.push_back({position[best.particle_lower], position[best.particle_higher]});
  }

  result.final_time = time;
  result.final_state.box_size = box;
  result.final_state.position = position;
  result.final_state.velocity.resize(n);
  for (std::size_t p = 0; p < n; ++p) result.final_state.velocity[p] = velocity[cluster[p]];
  result.cluster_ids = cluster;
  return result;
}

std::vector<MergeRecord> brute_force_aggregation(const ParticleState& initial,
                                                 std::size_t max_merges) {
  return brute_force_run(initial, max_merges).merges;
}

}  // namespace fractal::reference
