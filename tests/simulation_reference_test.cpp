// The engine's sticking phase against the brute-force reference (tests/reference): the same
// contact pairs in the same order, the same cluster sizes, times equal to 1e-9 relative.
// Scenes are seeded (std::mt19937_64 with our own uniform conversion), so failures replay.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <iterator>
#include <ostream>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "fractal/contact_time.hpp"
#include "fractal/particle_state.hpp"
#include "fractal/simulation.hpp"
#include "fractal/vec.hpp"
#include "campaign.hpp"
#include "reference/brute_force.hpp"

namespace fractal {
namespace {

using reference::brute_force_aggregation;
using reference::brute_force_run;
using reference::BruteForceResult;
using reference::BruteForceStop;

constexpr double kTimeTolerance = 1e-9;  // relative, with an absolute floor at |t| = 1
constexpr double kMinSeparation = 1.0 + 1e-6;

// ---------------------------------------------------------------------------------------
// Scene building

class SceneRng {
 public:
  explicit SceneRng(std::uint64_t seed) : engine_(seed) {}
  // 53 random bits into [0, 1); independent of the standard library's distributions.
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  std::size_t below(std::size_t n) { return static_cast<std::size_t>(uniform() * n); }

 private:
  std::mt19937_64 engine_;
};

ParticleState make_state(double box_size, std::vector<Vec2> positions, std::vector<Vec2> velocities) {
  ParticleState s;
  s.box_size = box_size;
  for (Vec2& p : positions) p = wrap(p, box_size);
  s.position = std::move(positions);
  s.velocity = std::move(velocities);
  return s;
}

double min_pair_distance(const ParticleState& s) {
  double best = kNever;
  for (std::size_t i = 0; i < s.size(); ++i) {
    for (std::size_t j = i + 1; j < s.size(); ++j) {
      best = std::min(best, minimum_image(Vec2(s.position[j] - s.position[i]), s.box_size).norm());
    }
  }
  return best;
}

bool far_enough(const std::vector<Vec2>& placed, const Vec2& p, double box_size) {
  for (const Vec2& q : placed) {
    if (minimum_image(Vec2(p - q), box_size).squaredNorm() <= kMinSeparation * kMinSeparation) {
      return false;
    }
  }
  return true;
}

void random_velocities(ParticleState& s, SceneRng& rng) {
  s.velocity.resize(s.size());
  for (Vec2& v : s.velocity) v = Vec2(rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5));
}

double box_for(std::size_t n, double packing) {
  return std::sqrt(static_cast<double>(n) * 3.14159265358979323846 / (4.0 * packing));
}

// Rejection sampling of positions in the region accept(p) (default: the whole box).
template <class Region>
ParticleState random_scene(std::size_t n, double box_size, std::uint64_t seed, Region region) {
  SceneRng rng(seed);
  std::vector<Vec2> positions;
  std::size_t attempts = 0;
  while (positions.size() < n) {
    if (++attempts > 10'000'000) throw std::runtime_error("random_scene: cannot place particles");
    const Vec2 p = region(rng, box_size);
    if (far_enough(positions, p, box_size)) positions.push_back(p);
  }
  ParticleState s = make_state(box_size, std::move(positions), {});
  random_velocities(s, rng);
  return s;
}

ParticleState random_scene(std::size_t n, double packing, std::uint64_t seed) {
  return random_scene(n, box_for(n, packing), seed, [](SceneRng& rng, double box) {
    return Vec2(rng.uniform(0.0, box), rng.uniform(0.0, box));
  });
}

// n particles on a random subset of an m x m square lattice (m = ceil(sqrt n)) filling the
// box, each displaced by at most 0.45 (a - 1) / sqrt 2 per axis, so neighbours stay > 1 apart.
ParticleState lattice_scene(std::size_t n, double packing, std::uint64_t seed) {
  SceneRng rng(seed);
  const double box = box_for(n, packing);
  const auto m = static_cast<std::size_t>(std::ceil(std::sqrt(static_cast<double>(n))));
  const double spacing = box / static_cast<double>(m);
  if (spacing < 1.01) throw std::runtime_error("lattice_scene: too dense for a square lattice");
  std::vector<std::size_t> sites(m * m);
  for (std::size_t k = 0; k < sites.size(); ++k) sites[k] = k;
  for (std::size_t k = sites.size(); k > 1; --k) std::swap(sites[k - 1], sites[rng.below(k)]);
  const double jitter = 0.45 * (spacing - 1.0 - 1e-3) / std::sqrt(2.0);
  std::vector<Vec2> positions;
  for (std::size_t k = 0; k < n; ++k) {
    const double x = (static_cast<double>(sites[k] % m) + 0.5) * spacing;
    const double y = (static_cast<double>(sites[k] / m) + 0.5) * spacing;
    positions.emplace_back(x + rng.uniform(-jitter, jitter), y + rng.uniform(-jitter, jitter));
  }
  ParticleState s = make_state(box, std::move(positions), {});
  random_velocities(s, rng);
  return s;
}

// ---------------------------------------------------------------------------------------
// Running and comparing

struct EngineRun {
  std::vector<MergeRecord> merges;
  StopReason reason = StopReason::done;
};

EngineRun run_engine(const ParticleState& initial, SimulationOptions options = {}) {
  options.log_merges = true;
  options.max_events = 50'000'000;  // a runaway engine fails the test instead of hanging it
  Simulation simulation(initial, CollisionRule::sticking, options);
  EngineRun run;
  run.reason = simulation.aggregate();
  run.merges = simulation.merges();
  return run;
}

std::string describe(const MergeRecord& m) {
  char text[160];
  std::snprintf(text, sizeof text, "{t=%.17g, i=%u, j=%u, size=%u}", m.time, m.particle_i,
                m.particle_j, m.cluster_size);
  return text;
}

bool same_time(double expected, double actual) {
  return std::abs(expected - actual) <= kTimeTolerance * std::max(1.0, std::abs(expected));
}

::testing::AssertionResult same_merge_log(const std::vector<MergeRecord>& reference,
                                          const std::vector<MergeRecord>& engine) {
  const std::size_t common = std::min(reference.size(), engine.size());
  for (std::size_t k = 0; k < common; ++k) {
    const MergeRecord& r = reference[k];
    const MergeRecord& e = engine[k];
    if (r.particle_i != e.particle_i || r.particle_j != e.particle_j ||
        r.cluster_size != e.cluster_size || !same_time(r.time, e.time)) {
      return ::testing::AssertionFailure()
             << "first differing merge is #" << k << " (of " << reference.size()
             << " reference, " << engine.size() << " engine): reference " << describe(r)
             << ", engine " << describe(e)
             << (k > 0 ? ", previous (equal) " + describe(reference[k - 1]) : std::string());
    }
  }
  if (reference.size() != engine.size()) {
    const bool reference_longer = reference.size() > engine.size();
    const MergeRecord& extra = reference_longer ? reference[common] : engine[common];
    return ::testing::AssertionFailure()
           << "logs agree on " << common << " merges, then the "
           << (reference_longer ? "reference" : "engine") << " has more: reference "
           << reference.size() << ", engine " << engine.size() << "; first extra "
           << describe(extra);
  }
  return ::testing::AssertionSuccess();
}

void expect_engine_matches(const ParticleState& scene, const BruteForceResult& reference) {
  const EngineRun engine = run_engine(scene);
  EXPECT_TRUE(same_merge_log(reference.merges, engine.merges));
  if (reference.stop == BruteForceStop::one_cluster) {
    EXPECT_EQ(engine.reason, StopReason::done) << "engine stopped with " << to_string(engine.reason);
  }
}

// Extent of every cluster at the end of a reference run: unwraps each cluster along its
// merge edges (each a contact of length 1, so the minimum image is the true offset).
double largest_cluster_extent(const BruteForceResult& run) {
  const ParticleState& s = run.final_state;
  const std::size_t n = s.size();
  std::vector<std::vector<std::uint32_t>> neighbours(n);
  for (const MergeRecord& m : run.merges) {
    neighbours[m.particle_i].push_back(m.particle_j);
    neighbours[m.particle_j].push_back(m.particle_i);
  }
  std::vector<Vec2> unwrapped(n);
  std::vector<bool> seen(n, false);
  double largest = 0.0;
  for (std::uint32_t root = 0; root < n; ++root) {
    if (seen[root]) continue;
    std::vector<std::uint32_t> stack{root};
    seen[root] = true;
    unwrapped[root] = s.position[root];
    Vec2 lo = unwrapped[root];
    Vec2 hi = unwrapped[root];
    while (!stack.empty()) {
      const std::uint32_t p = stack.back();
      stack.pop_back();
      for (std::uint32_t q : neighbours[p]) {
        if (seen[q]) continue;
        seen[q] = true;
        unwrapped[q] = unwrapped[p] + minimum_image(Vec2(s.position[q] - s.position[p]), s.box_size);
        lo = lo.cwiseMin(unwrapped[q]);
        hi = hi.cwiseMax(unwrapped[q]);
        stack.push_back(q);
      }
    }
    largest = std::max({largest, hi.x() - lo.x() + 1.0, hi.y() - lo.y() + 1.0});
  }
  return largest;
}

bool some_merge_across_boundary(const BruteForceResult& run, double box_size) {
  for (const auto& c : run.contacts) {
    const Vec2 d = c.position_j - c.position_i;
    if (std::abs(d.x()) > 0.5 * box_size || std::abs(d.y()) > 0.5 * box_size) return true;
  }
  return false;
}

// ---------------------------------------------------------------------------------------
// The reference on cases worked out by hand

TEST(BruteForceReference, HeadOnPair) {
  const ParticleState s = make_state(10.0, {{0.0, 0.0}, {3.0, 0.0}}, {{0.5, 0.0}, {-0.5, 0.0}});
  const BruteForceResult run = brute_force_run(s);
  ASSERT_EQ(run.merges.size(), 1u);
  EXPECT_NEAR(run.merges[0].time, 2.0, 1e-12);
  EXPECT_EQ(run.merges[0].particle_i, 0u);
  EXPECT_EQ(run.merges[0].particle_j, 1u);
  EXPECT_EQ(run.merges[0].cluster_size, 2u);
  EXPECT_EQ(run.stop, BruteForceStop::one_cluster);
  EXPECT_EQ(run.final_state.velocity[0], Vec2(0.0, 0.0));
  EXPECT_EQ(run.cluster_ids, (std::vector<std::uint32_t>{0, 0}));
}

TEST(BruteForceReference, HeadOnAcrossTheBoundary) {
  // Directly they are 8 apart and receding; across x = 0 they are 2 apart and approaching.
  const ParticleState s = make_state(10.0, {{0.5, 5.0}, {8.5, 5.0}}, {{-0.5, 0.0}, {0.5, 0.0}});
  const auto merges = brute_force_aggregation(s);
  ASSERT_EQ(merges.size(), 1u);
  EXPECT_NEAR(merges[0].time, 1.0, 1e-12);
  EXPECT_EQ(merges[0].particle_i, 0u);
  EXPECT_EQ(merges[0].particle_j, 1u);
}

TEST(BruteForceReference, DiagonalAcrossTheCorner) {
  // Minimum image of 1 minus 0 is (-1, -1); relative velocity (1, 1): |(-1 + t)(1, 1)| = 1.
  const ParticleState s =
      make_state(10.0, {{0.5, 0.5}, {9.5, 9.5}}, {{-0.5, -0.5}, {0.5, 0.5}});
  const auto merges = brute_force_aggregation(s);
  ASSERT_EQ(merges.size(), 1u);
  EXPECT_NEAR(merges[0].time, 1.0 - 1.0 / std::sqrt(2.0), 1e-12);
}

TEST(BruteForceReference, ThreeInALine) {
  // 1 hits 0 at t = 1; the pair moves at -1/2, 2 closes the gap of 2 at speed 1/2: t = 5.
  const ParticleState s = make_state(20.0, {{0.0, 0.0}, {2.0, 0.0}, {5.0, 0.0}},
                                     {{0.0, 0.0}, {-1.0, 0.0}, {-1.0, 0.0}});
  const auto merges = brute_force_aggregation(s);
  ASSERT_EQ(merges.size(), 2u);
  EXPECT_NEAR(merges[0].time, 1.0, 1e-12);
  EXPECT_EQ(merges[0].particle_i, 0u);
  EXPECT_EQ(merges[0].particle_j, 1u);
  EXPECT_NEAR(merges[1].time, 5.0, 1e-12);
  EXPECT_EQ(merges[1].particle_i, 1u);
  EXPECT_EQ(merges[1].particle_j, 2u);
  EXPECT_EQ(merges[1].cluster_size, 3u);
}

TEST(BruteForceReference, LargerClusterKeepsItsId) {
  // 3 hits 2 at t = 1 (cluster 2, velocity -1/2); 0 hits 2 at t = 4.5 (cluster 2 keeps its
  // id, velocity -1/6); the cluster's particle 0 reaches particle 1 at t = 4.5 + 6.25 * 6.
  const ParticleState s =
      make_state(20.0, {{5.0, 0.0}, {0.0, 0.0}, {10.0, 0.0}, {12.0, 0.0}},
                 {{0.5, 0.0}, {0.0, 0.0}, {0.0, 0.0}, {-1.0, 0.0}});
  const BruteForceResult run = brute_force_run(s);
  ASSERT_EQ(run.merges.size(), 3u);
  EXPECT_NEAR(run.merges[0].time, 1.0, 1e-12);
  EXPECT_EQ(run.merges[0].particle_i, 2u);
  EXPECT_EQ(run.merges[0].particle_j, 3u);
  EXPECT_NEAR(run.merges[1].time, 4.5, 1e-12);
  EXPECT_EQ(run.merges[1].particle_i, 0u);  // cluster 0 has the lower id
  EXPECT_EQ(run.merges[1].particle_j, 2u);
  EXPECT_EQ(run.merges[1].cluster_size, 3u);
  EXPECT_NEAR(run.merges[2].time, 42.0, 1e-9);
  EXPECT_EQ(run.merges[2].particle_i, 1u);  // cluster 1 is lower than cluster 2
  EXPECT_EQ(run.merges[2].particle_j, 0u);
  EXPECT_EQ(run.merges[2].cluster_size, 4u);
  EXPECT_EQ(run.cluster_ids, (std::vector<std::uint32_t>{2, 2, 2, 2}));
  EXPECT_NEAR(run.final_state.velocity[1].x(), -0.125, 1e-15);
}

TEST(BruteForceReference, SimultaneousContactsFollowTheTotalOrder) {
  // Mirror-symmetric: 1 hits 0 and 2 hits 3 at t = 1 exactly; the lower cluster ids go first.
  const ParticleState s =
      make_state(20.0, {{2.0, 0.0}, {0.0, 0.0}, {10.0, 0.0}, {12.0, 0.0}},
                 {{-0.5, 0.0}, {0.5, 0.0}, {0.5, 0.0}, {-0.5, 0.0}});
  const auto merges = brute_force_aggregation(s);
  ASSERT_GE(merges.size(), 2u);
  EXPECT_EQ(merges[0].time, 1.0);
  EXPECT_EQ(merges[1].time, 1.0);
  EXPECT_EQ(merges[0].particle_i, 0u);
  EXPECT_EQ(merges[0].particle_j, 1u);
  EXPECT_EQ(merges[1].particle_i, 2u);
  EXPECT_EQ(merges[1].particle_j, 3u);
}

TEST(BruteForceReference, StopsWhenNothingMovesRelatively) {
  ParticleState s = random_scene(30, 0.1, 7);
  for (Vec2& v : s.velocity) v = Vec2(0.125, -0.25);
  const BruteForceResult run = brute_force_run(s);
  EXPECT_TRUE(run.merges.empty());
  EXPECT_EQ(run.stop, BruteForceStop::no_relative_motion);
}

TEST(BruteForceReference, StopsAfterTheLastPossibleMerge) {
  // 0 and 1 merge head on into a cluster at rest; 2 is at rest too: nothing else can happen.
  const ParticleState s = make_state(20.0, {{0.0, 0.0}, {3.0, 0.0}, {10.0, 10.0}},
                                     {{0.5, 0.0}, {-0.5, 0.0}, {0.0, 0.0}});
  const BruteForceResult run = brute_force_run(s);
  ASSERT_EQ(run.merges.size(), 1u);
  EXPECT_EQ(run.stop, BruteForceStop::no_relative_motion);
}

TEST(BruteForceReference, GivesUpOnAPeriodicMiss) {
  // Relative motion along x with a y offset of 3: the relative path never comes within 1.
  const ParticleState s = make_state(10.0, {{1.0, 1.0}, {1.0, 4.0}}, {{0.0, 0.0}, {0.5, 0.0}});
  const BruteForceResult run = brute_force_run(s, SIZE_MAX, 50);
  EXPECT_TRUE(run.merges.empty());
  EXPECT_EQ(run.stop, BruteForceStop::gave_up);
}

TEST(BruteForceReference, MaxMergesGivesAPrefix) {
  const ParticleState s = random_scene(40, 0.2, 11);
  const auto full = brute_force_aggregation(s);
  const auto prefix = brute_force_aggregation(s, 5);
  ASSERT_EQ(full.size(), 39u);
  ASSERT_EQ(prefix.size(), 5u);
  EXPECT_TRUE(same_merge_log(std::vector<MergeRecord>(full.begin(), full.begin() + 5), prefix));
}

TEST(BruteForceReference, ConservesMomentumAndSeparatesClusters) {
  const ParticleState s = random_scene(60, 0.3, 12);
  const BruteForceResult run = brute_force_run(s, 30);
  Vec2 before = Vec2::Zero();
  Vec2 after = Vec2::Zero();
  for (std::size_t p = 0; p < s.size(); ++p) {
    before += s.velocity[p];
    after += run.final_state.velocity[p];
  }
  EXPECT_NEAR(before.x(), after.x(), 1e-12);
  EXPECT_NEAR(before.y(), after.y(), 1e-12);
  const ParticleState& f = run.final_state;
  for (std::size_t i = 0; i < f.size(); ++i) {
    for (std::size_t j = i + 1; j < f.size(); ++j) {
      if (run.cluster_ids[i] == run.cluster_ids[j]) continue;
      EXPECT_GT(minimum_image(Vec2(f.position[j] - f.position[i]), f.box_size).norm(), 1.0 - 1e-9)
          << "particles " << i << " and " << j << " of different clusters overlap";
    }
  }
}

// Two particles: the first contact is the first over every lattice image, which for a short
// list of images can be enumerated directly, with no horizon at all.
double two_particle_contact_by_enumeration(const ParticleState& s, int images) {
  const Vec2 r0 = minimum_image(Vec2(s.position[1] - s.position[0]), s.box_size);
  const Vec2 u = s.velocity[1] - s.velocity[0];
  double best = kNever;
  for (int kx = -images; kx <= images; ++kx) {
    for (int ky = -images; ky <= images; ++ky) {
      best = std::min(best, contact_time(Vec2(r0.x() + kx * s.box_size, r0.y() + ky * s.box_size), u));
    }
  }
  return best;
}

// Slightly irrational directions in a large box: the relative path crosses the box several
// times before it passes within 1 of the other particle.
std::vector<ParticleState> long_flight_scenes() {
  const double box = 50.0;
  struct Flight {
    double offset_y;  // initial separation (box / 2, offset_y * box)
    double angle;     // of the relative velocity, radians
  };
  // Relative travel before contact, in box lengths: about 4.5, 8.0, 4.8, 8.0 and 31.
  const Flight flights[] = {{0.37, 0.1 * std::sqrt(2.0)},
                            {0.37, 0.5 * std::sqrt(5.0) - 0.5},
                            {0.37, 0.2 * std::sqrt(3.0)},
                            {0.29, 0.2 * std::sqrt(3.0)},
                            {0.37, 0.05 * std::sqrt(3.0)}};
  std::vector<ParticleState> scenes;
  for (const Flight& f : flights) {
    const Vec2 v0(0.03, -0.02);
    const Vec2 v1 = v0 + 0.4 * Vec2(std::cos(f.angle), std::sin(f.angle));
    scenes.push_back(
        make_state(box, {{10.0, 10.0}, {10.0 + 0.5 * box, 10.0 + f.offset_y * box}}, {v0, v1}));
  }
  return scenes;
}

TEST(BruteForceReference, LongFlightsMatchDirectEnumeration) {
  for (const ParticleState& s : long_flight_scenes()) {
    const auto merges = brute_force_aggregation(s);
    const double expected = two_particle_contact_by_enumeration(s, 60);
    ASSERT_NE(expected, kNever);
    ASSERT_EQ(merges.size(), 1u);
    EXPECT_NEAR(merges[0].time, expected, 1e-9 * expected);
    const double travel = expected * (s.velocity[1] - s.velocity[0]).norm();
    EXPECT_GT(travel, 3.0 * s.box_size) << "scene no longer tests a long flight";
  }
}

// ---------------------------------------------------------------------------------------
// Engine against the reference: random scenes over packing fractions and sizes

enum class Layout : std::uint8_t { random, lattice };

struct SceneSpec {
  double packing = 0.0;
  std::size_t particles = 0;
  std::uint64_t seed = 0;
  Layout layout = Layout::random;
};

ParticleState build(const SceneSpec& spec) {
  return spec.layout == Layout::random ? random_scene(spec.particles, spec.packing, spec.seed)
                                       : lattice_scene(spec.particles, spec.packing, spec.seed);
}

// GoogleTest would otherwise print the structs' bytes, padding included.
void PrintTo(const SceneSpec& s, std::ostream* os) {
  *os << "{packing " << s.packing << ", N " << s.particles << ", seed " << s.seed << ", "
      << (s.layout == Layout::random ? "random" : "lattice") << "}";
}

std::string scene_name(const ::testing::TestParamInfo<SceneSpec>& info) {
  const SceneSpec& s = info.param;
  std::string nu = std::to_string(static_cast<int>(std::lround(s.packing * 100)));
  return "nu0p" + std::string(nu.size() < 2 ? "0" : "") + nu + "_N" + std::to_string(s.particles) +
         "_seed" + std::to_string(s.seed) + (s.layout == Layout::random ? "_random" : "_lattice");
}

std::vector<SceneSpec> random_scene_specs() {
  const double packings[] = {0.01, 0.05, 0.1, 0.2, 0.3, 0.5};
  const std::size_t sizes[] = {20, 35, 50, 75, 100, 120, 150, 150, 300};
  std::vector<SceneSpec> specs;
  for (std::size_t d = 0; d < std::size(packings); ++d) {
    for (std::size_t k = 0; k < std::size(sizes); ++k) {
      SceneSpec spec;
      spec.packing = packings[d];
      spec.particles = sizes[k];
      spec.seed = 1000 * (d + 1) + k;
      // Random sequential placement jams near 0.55; the densest scenes use a lattice.
      spec.layout = packings[d] >= 0.5 || (packings[d] >= 0.3 && k % 2 == 1) ? Layout::lattice
                                                                             : Layout::random;
      specs.push_back(spec);
    }
  }
  // Dilute and large, where clusters fly far between merges.
  specs.push_back({0.01, 200, 9001, Layout::random});
  specs.push_back({0.01, 200, 9002, Layout::random});
  return specs;
}

class EngineMatchesReference : public ::testing::TestWithParam<SceneSpec> {};

TEST_P(EngineMatchesReference, SameMergeLog) {
  const ParticleState scene = build(GetParam());
  ASSERT_GT(min_pair_distance(scene), kMinSeparation);
  const BruteForceResult reference = brute_force_run(scene);
  ASSERT_EQ(reference.stop, BruteForceStop::one_cluster);
  ASSERT_EQ(reference.merges.size(), scene.size() - 1);
  expect_engine_matches(scene, reference);
}

INSTANTIATE_TEST_SUITE_P(Scenes, EngineMatchesReference, ::testing::ValuesIn(random_scene_specs()),
                         scene_name);

// ---------------------------------------------------------------------------------------
// Engine against the reference: scenes built for one feature each

// Particles crowded into a band across x = 0 (and, for odd seeds, a second band across y = 0),
// so that clusters form across the periodic boundary and keep straddling it.
class WrappingClusters : public ::testing::TestWithParam<std::uint64_t> {};

TEST_P(WrappingClusters, SameMergeLog) {
  const std::uint64_t seed = GetParam();
  const bool cross = seed % 2 == 1;
  const double box = 20.0;
  const ParticleState scene =
      random_scene(cross ? 50 : 30, box, seed, [cross](SceneRng& rng, double l) {
        const double a = rng.uniform(-2.5, 2.5);
        const double b = rng.uniform(0.0, l);
        return (cross && rng.uniform() < 0.5) ? Vec2(b, a) : Vec2(a, b);
      });
  ASSERT_GT(min_pair_distance(scene), kMinSeparation);
  const BruteForceResult reference = brute_force_run(scene);
  ASSERT_EQ(reference.stop, BruteForceStop::one_cluster);
  EXPECT_TRUE(some_merge_across_boundary(reference, box)) << "scene no longer merges across x = 0";
  expect_engine_matches(scene, reference);
}

INSTANTIATE_TEST_SUITE_P(Seeds, WrappingClusters, ::testing::Values(21, 22, 23, 24));

// Small dense boxes: the clusters outgrow half the box, then the box.
struct SmallBoxSpec {
  std::size_t particles;
  double box_size;
  std::uint64_t seed;
  Layout layout;
};

void PrintTo(const SmallBoxSpec& s, std::ostream* os) {
  *os << "{N " << s.particles << ", L " << s.box_size << ", seed " << s.seed << ", "
      << (s.layout == Layout::random ? "random" : "lattice") << "}";
}

class ClustersLargerThanHalfTheBox : public ::testing::TestWithParam<SmallBoxSpec> {};

TEST_P(ClustersLargerThanHalfTheBox, SameMergeLog) {
  const SmallBoxSpec& spec = GetParam();
  const double packing = packing_fraction(spec.particles, spec.box_size);
  const ParticleState scene = spec.layout == Layout::random
                                  ? random_scene(spec.particles, packing, spec.seed)
                                  : lattice_scene(spec.particles, packing, spec.seed);
  ASSERT_NEAR(scene.box_size, spec.box_size, 1e-12);
  ASSERT_GT(min_pair_distance(scene), kMinSeparation);
  const BruteForceResult reference = brute_force_run(scene);
  ASSERT_EQ(reference.stop, BruteForceStop::one_cluster);
  EXPECT_GT(largest_cluster_extent(reference), 0.5 * spec.box_size)
      << "the final cluster no longer outgrows half the box";
  expect_engine_matches(scene, reference);
}

INSTANTIATE_TEST_SUITE_P(Scenes, ClustersLargerThanHalfTheBox,
                         ::testing::Values(SmallBoxSpec{60, 12.0, 31, Layout::random},
                                           SmallBoxSpec{60, 12.0, 32, Layout::random},
                                           SmallBoxSpec{60, 12.0, 33, Layout::lattice},
                                           SmallBoxSpec{50, 9.0, 34, Layout::lattice},
                                           SmallBoxSpec{25, 6.0, 35, Layout::lattice}));

TEST(EngineMatchesReferenceOn, LongFlights) {
  for (const ParticleState& scene : long_flight_scenes()) {
    const BruteForceResult reference = brute_force_run(scene);
    ASSERT_EQ(reference.merges.size(), 1u);
    expect_engine_matches(scene, reference);
  }
}

TEST(EngineMatchesReferenceOn, LongFlightOfThree) {
  // A third particle drifting with particle 0: the pair that meets first is decided far away.
  ParticleState scene = long_flight_scenes()[0];
  scene.position.push_back(Vec2(35.0, 5.0));
  scene.velocity.push_back(scene.velocity[0] + Vec2(-0.011, 0.0031));
  const BruteForceResult reference = brute_force_run(scene);
  ASSERT_EQ(reference.merges.size(), 2u);
  expect_engine_matches(scene, reference);
}

TEST(EngineMatchesReferenceOn, HandWorkedScenes) {
  const ParticleState scenes[] = {
      make_state(10.0, {{0.0, 0.0}, {3.0, 0.0}}, {{0.5, 0.0}, {-0.5, 0.0}}),
      make_state(10.0, {{0.5, 5.0}, {8.5, 5.0}}, {{-0.5, 0.0}, {0.5, 0.0}}),
      make_state(10.0, {{0.5, 0.5}, {9.5, 9.5}}, {{-0.5, -0.5}, {0.5, 0.5}}),
      make_state(20.0, {{0.0, 0.0}, {2.0, 0.0}, {5.0, 0.0}}, {{0.0, 0.0}, {-1.0, 0.0}, {-1.0, 0.0}}),
      make_state(20.0, {{5.0, 0.0}, {0.0, 0.0}, {10.0, 0.0}, {12.0, 0.0}},
                 {{0.5, 0.0}, {0.0, 0.0}, {0.0, 0.0}, {-1.0, 0.0}}),
  };
  for (std::size_t k = 0; k < std::size(scenes); ++k) {
    SCOPED_TRACE("hand-worked scene " + std::to_string(k));
    const BruteForceResult reference = brute_force_run(scenes[k]);
    expect_engine_matches(scenes[k], reference);
  }
}

TEST(EngineMatchesReferenceOn, NoRelativeMotion) {
  ParticleState scene = random_scene(30, 0.1, 41);
  for (Vec2& v : scene.velocity) v = Vec2(0.125, -0.25);
  const EngineRun engine = run_engine(scene);
  EXPECT_TRUE(engine.merges.empty()) << "first merge " << describe(engine.merges.front());
  EXPECT_EQ(engine.reason, StopReason::no_more_events) << to_string(engine.reason);
}

TEST(EngineMatchesReferenceOn, StopsAfterTheLastPossibleMerge) {
  const ParticleState scene = make_state(20.0, {{0.0, 0.0}, {3.0, 0.0}, {10.0, 10.0}},
                                         {{0.5, 0.0}, {-0.5, 0.0}, {0.0, 0.0}});
  const BruteForceResult reference = brute_force_run(scene);
  ASSERT_EQ(reference.stop, BruteForceStop::no_relative_motion);
  const EngineRun engine = run_engine(scene);
  EXPECT_TRUE(same_merge_log(reference.merges, engine.merges));
  EXPECT_EQ(engine.reason, StopReason::no_more_events) << to_string(engine.reason);
}


// ---------------------------------------------------------------------------------------
// Engine against the reference: a campaign of random scenes (tests/campaign.hpp)

// Scenes from 10 to 300 particles at packing fractions from 0.005 to 0.55, placed at random
// or on a jittered lattice, some with the whole scene drifting, some with a share of the
// particles all moving alike, with near lists for clusters from 2 to 64 particles or none:
// the merge log must equal the reference's (as above). (Thread counts are the SaveLoad
// campaign's: at these sizes the engine's predictions never run in parallel.)
TEST(EngineMatchesReferenceOn, RandomCampaign) {
  const testing_campaign::Campaign c = testing_campaign::campaign();
  std::uint64_t gave_up = 0;
  testing_campaign::run_scenes(c, [&](std::uint64_t seed) {
    testing_campaign::CampaignRng rng(seed, 0x5eed'0f'ae'fe'ec'00ULL);
    double packing = rng.log_uniform(0.005, 0.55);
    const auto particles = static_cast<std::size_t>(rng.between(10, rng.chance(0.2) ? 300 : 120));
    const bool lattice = packing > 0.35 || (packing > 0.15 && rng.chance(0.5));
    if (lattice) {  // lattice_scene needs a spacing of 1.01 on its ceil(sqrt N) sites a row
      const double m = std::ceil(std::sqrt(static_cast<double>(particles)));
      packing = std::min(packing, static_cast<double>(particles) * 3.14159265358979323846 / (4.0 * 1.05 * 1.05 * m * m));
    }
    const std::uint64_t scene_seed = rng.bits();
    ParticleState scene =
        lattice ? lattice_scene(particles, packing, scene_seed) : random_scene(particles, packing, scene_seed);
    if (rng.chance(0.25)) {
      const Vec2 drift(rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0));
      for (Vec2& v : scene.velocity) v += drift;
    }
    const bool shared = rng.chance(0.2);
    if (shared) {  // a share of the particles all with one velocity: pairs that never approach
      const double share = rng.uniform(0.1, 0.7);
      const Vec2 common = scene.velocity[0];
      for (Vec2& v : scene.velocity) {
        if (rng.chance(share)) v = common;
      }
    }
    rng.between(1, 3);  // (was a thread count: kept, so that seeds give the scenes of bench/RESULTS.md)
    SimulationOptions options;
    options.near_list_size = rng.chance(0.2) ? 0 : static_cast<std::uint32_t>(rng.between(2, 64));
    options.near_list_skin = rng.uniform(0.05, 1.0);
    SCOPED_TRACE("N " + std::to_string(particles) + ", packing " + std::to_string(packing) +
                 (lattice ? ", lattice" : ", random") + ", near lists " + std::to_string(options.near_list_size) +
                 (shared ? ", shared velocities" : ""));
    ASSERT_GT(min_pair_distance(scene), kMinSeparation);
    const BruteForceResult reference = brute_force_run(scene);
    if (reference.stop == BruteForceStop::gave_up) {  // no verdict to compare with (never seen so far)
      ++gave_up;
      return;
    }
    const EngineRun engine = run_engine(scene, options);
    ASSERT_TRUE(same_merge_log(reference.merges, engine.merges));
    if (reference.stop == BruteForceStop::one_cluster) {
      ASSERT_EQ(engine.reason, StopReason::done) << to_string(engine.reason);
    }
  });
  std::printf("campaign: %llu scenes from seed %llu, %llu without a reference verdict\n",
              static_cast<unsigned long long>(c.scenes), static_cast<unsigned long long>(c.first_seed),
              static_cast<unsigned long long>(gave_up));
  // Scenes the reference gave up on prove nothing; most of the campaign must be checked.
  EXPECT_LE(gave_up * 10, c.scenes) << gave_up << " of " << c.scenes << " scenes without a reference verdict";
}

}  // namespace
}  // namespace fractal
