// A brute-force reference for the sticking phase: O(N²) particle pairs per event, every
// periodic image the relative path can reach, no windows, no trees, no queue. Test code only;
// it exists so that the engine's merge log has something obviously correct to agree with.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "fractal/particle_state.hpp"
#include "fractal/vec.hpp"

namespace fractal::reference {

enum class BruteForceStop : std::uint8_t {
  one_cluster,         // every particle in one cluster
  max_merges,          // the caller's limit was reached
  no_relative_motion,  // all clusters have exactly the same velocity: nothing can ever touch
  gave_up,             // max_empty_horizons horizons in a row without a contact
};

// Where the two touching particles were (wrapped into [0, L)) at the moment of a merge;
// lets tests check that a scene really merges across the periodic boundary.
struct MergeContact {
  Vec2 position_i;
  Vec2 position_j;
};

struct BruteForceResult {
  std::vector<MergeRecord> merges;
  std::vector<MergeContact> contacts;  // one per merge, same order
  BruteForceStop stop = BruteForceStop::one_cluster;
  double final_time = 0.0;          // the time the state below refers to
  ParticleState final_state;        // positions wrapped into [0, L), velocities per particle
  std::vector<std::uint32_t> cluster_ids;  // cluster id of each particle at final_time
};

// Runs the sticking rule from `initial` until one cluster is left, max_merges merges have
// happened, no contact can ever happen (all cluster velocities equal), or max_empty_horizons
// consecutive horizons (each lets the fastest pair travel one box length) found no contact.
BruteForceResult brute_force_run(const ParticleState& initial,
                                 std::size_t max_merges = SIZE_MAX,
                                 std::size_t max_empty_horizons = 100000);

// The merge log of brute_force_run.
std::vector<MergeRecord> brute_force_aggregation(const ParticleState& initial,
                                                 std::size_t max_merges = SIZE_MAX);

}  // namespace fractal::reference
