// Observables on constructed inputs with known answers: power laws with exact exponents,
// a filled disk (d = 2), a straight chain (d = 1), the Vicsek fractal (d = log 5 / log 3),
// and clusters that cross the periodic boundary or are longer than the box.
#include "fractal/analysis.hpp"

#include <gtest/gtest.h>

#include <cmath>

#include "fractal/initial_state.hpp"
#include "fractal/simulation.hpp"

namespace fractal {
namespace {

// Unit disks on a triangular lattice (touching neighbours) inside a circle of radius R.
std::vector<Vec2> filled_disk(double radius) {
  std::vector<Vec2> p;
  const double row = std::sqrt(3.0) / 2.0;
  const int rows = static_cast<int>(radius / row) + 1;
  for (int j = -rows; j <= rows; ++j) {
    const double shift = (j % 2 == 0) ? 0.0 : 0.5;
    for (int i = -static_cast<int>(radius) - 1; i <= static_cast<int>(radius) + 1; ++i) {
      const Vec2 q(i + shift, j * row);
      if (q.norm() <= radius) p.push_back(q);
    }
  }
  return p;
}

std::vector<Vec2> straight_chain(std::size_t n, Vec2 direction) {
  direction.normalize();
  std::vector<Vec2> p;
  for (std::size_t i = 0; i < n; ++i) p.push_back(direction * static_cast<double>(i));
  return p;
}

// Cross-shaped Vicsek fractal of 5^level unit disks on the integer lattice: each level puts
// copies of the previous one at the centre and at distance 3^(level-1) along ±x and ±y.
// Neighbouring copies touch, so the set is one cluster. d = log 5 / log 3.
std::vector<Vec2> vicsek(int level) {
  std::vector<Vec2> p{Vec2(0.0, 0.0)};
  double step = 1.0;
  for (int l = 0; l < level; ++l) {
    std::vector<Vec2> next;
    next.reserve(p.size() * 5);
    for (const Vec2& offset : {Vec2(0, 0), Vec2(step, 0), Vec2(-step, 0), Vec2(0, step), Vec2(0, -step)}) {
      for (const Vec2& q : p) next.push_back(q + offset);
    }
    p = std::move(next);
    step *= 3.0;
  }
  return p;
}

std::vector<Vec2> shifted_and_wrapped(const std::vector<Vec2>& p, const Vec2& shift, double box) {
  std::vector<Vec2> out;
  for (const Vec2& q : p) out.push_back(wrap(Vec2(q + shift), box));
  return out;
}

// --- power-law fit ----------------------------------------------------------------------

TEST(PowerLawFit, RecoversAnExactExponentAndPrefactor) {
  std::vector<double> x, y;
  for (int i = 1; i <= 30; ++i) {
    x.push_back(0.5 * i);
    y.push_back(3.0 * std::pow(0.5 * i, 1.7));
  }
  const PowerLawFit fit = fit_power_law(x, y);
  ASSERT_TRUE(fit.valid());
  EXPECT_NEAR(fit.exponent, 1.7, 1e-12);
  EXPECT_NEAR(fit.prefactor, 3.0, 1e-11);
  EXPECT_LT(fit.exponent_error, 1e-12);
  EXPECT_EQ(fit.points, 30u);
  EXPECT_DOUBLE_EQ(fit.x_min, 0.5);
  EXPECT_DOUBLE_EQ(fit.x_max, 15.0);
}

TEST(PowerLawFit, UsesOnlyTheRangeAndSkipsNonPositivePoints) {
  // y = x^-1.26 on [2, 10), garbage outside it and a zero inside it.
  std::vector<double> x, y;
  for (int i = 0; i < 14; ++i) {
    x.push_back(std::pow(10.0, 0.1 * i));
    y.push_back(i >= 2 && i < 10 ? 5.0 * std::pow(x.back(), -1.26) : 1e9);
  }
  y[5] = 0.0;
  const PowerLawFit fit = fit_power_law(x, y, 2, 10);
  EXPECT_NEAR(fit.exponent, -1.26, 1e-12);
  EXPECT_EQ(fit.points, 7u);
  EXPECT_EQ(fit.first, 2u);
  EXPECT_EQ(fit.last, 10u);
}

TEST(PowerLawFit, ErrorMatchesTheTextbookFormula) {
  // log y = 2 log x + e with alternating residuals: slope stays 2, the error is known.
  std::vector<double> x{1, 2, 4, 8}, y;
  const double e[] = {0.1, -0.1, 0.1, -0.1};
  for (int i = 0; i < 4; ++i) y.push_back(std::exp(2.0 * std::log(x[i]) + e[i]));
  const PowerLawFit fit = fit_power_law(x, y);
  const double l2 = std::log(2.0);
  const double sxx = l2 * l2 * 5.0;  // log x = 0, l2, 2 l2, 3 l2: sum (k - 1.5)^2 = 5
  // Slope of the residual pattern: sum (k - 1.5) e_k = -0.2, over sxx.
  const double slope = 2.0 + (-0.2 * l2) / sxx;
  EXPECT_NEAR(fit.exponent, slope, 1e-12);
  double ssr = 0.0;
  for (int i = 0; i < 4; ++i) {
    const double r = std::log(y[i]) - (std::log(fit.prefactor) + fit.exponent * std::log(x[i]));
    ssr += r * r;
  }
  EXPECT_NEAR(fit.exponent_error, std::sqrt(ssr / 2.0 / sxx), 1e-12);
}

TEST(PowerLawFit, TooFewPointsIsInvalid) {
  std::vector<double> x{1.0, 2.0}, y{1.0, 0.0};
  EXPECT_FALSE(fit_power_law(x, y).valid());
  EXPECT_TRUE(std::isnan(fit_power_law(x, y).exponent));
  std::vector<double> same{3.0, 3.0}, any{1.0, 2.0};
  EXPECT_FALSE(fit_power_law(same, any).valid());
}

// --- counting ---------------------------------------------------------------------------

TEST(CountWithinRadii, CountsInclusiveOfTheRadiusAndTheCentre) {
  const std::vector<Vec2> p{{0, 0}, {1, 0}, {2, 0}, {3, 0}};
  const std::vector<std::uint32_t> centres{0, 1};
  const std::vector<double> r{0.5, 1.0, 2.0, 10.0};
  const auto counts = count_within_radii(p, centres, r, 0.0);
  EXPECT_EQ(counts[0], (std::vector<std::uint32_t>{1, 2, 3, 4}));
  EXPECT_EQ(counts[1], (std::vector<std::uint32_t>{1, 3, 4, 4}));
  // Periodic: in a box of 4 particle 3 is next to particle 0.
  const auto periodic = count_within_radii(p, centres, r, 4.0);
  EXPECT_EQ(periodic[0], (std::vector<std::uint32_t>{1, 3, 4, 4}));
}

// A particle exactly at the largest radius counts for it; one beyond them all for none.
TEST(CountWithinRadii, TheLargestRadiusIsInclusiveAndWhatLiesBeyondIsLeftOut) {
  const std::vector<Vec2> p{{0, 0}, {1, 0}, {2, 0}, {3, 0}, {0, 2.5}};
  const std::vector<std::uint32_t> centres{0, 3};
  const std::vector<double> r{0.5, 1.0, 2.0};
  const auto counts = count_within_radii(p, centres, r, 0.0);
  EXPECT_EQ(counts[0], (std::vector<std::uint32_t>{1, 2, 3}));
  EXPECT_EQ(counts[1], (std::vector<std::uint32_t>{1, 2, 3}));
}

// --- fractal dimension on known sets ----------------------------------------------------

TEST(FractalDimension, FilledBoxIsTwo) {
  // A square lattice of touching disks filling the periodic box: the cluster touches its own
  // images, so distances are periodic, and every centre sees the same uniform density.
  const double box = 120.0;
  std::vector<Vec2> filled;
  for (int i = 0; i < 120; ++i) {
    for (int j = 0; j < 120; ++j) filled.push_back(Vec2(0.5 + i, 0.5 + j));
  }
  const FractalDimensionResult r = fractal_dimension(filled, box);
  EXPECT_TRUE(r.wraps_around);
  EXPECT_TRUE(r.periodic_distances);
  EXPECT_NEAR(r.all.dimension, 2.0, 0.05);
  EXPECT_NEAR(r.inner_third.dimension, 2.0, 0.05);
  EXPECT_NEAR(r.outer_third.dimension, 2.0, 0.05);
  EXPECT_EQ(r.all.centres.size(), 10u);
  EXPECT_EQ(r.all.fit.points, r.radius.size() - 2);
}

TEST(FractalDimension, FilledDiskIsTwoAwayFromItsRim) {
  // A finite disk: circles around centres near the rim reach outside it, so N(r) grows
  // slower than r^2 at the largest radii fitted. Centres in the inner third see a full disk
  // up to r_max = Rg = R/sqrt 2 (measured 2.00); centres anywhere give 1.94 on average over
  // seeds (1.89-1.98) and the outer third about 1.84: the method's edge effect, which a
  // fractal cluster's rim has too.
  const auto disk = filled_disk(100.0);
  const FractalDimensionResult r = fractal_dimension(disk, 0.0);
  EXPECT_EQ(r.components, 1u);
  EXPECT_FALSE(r.periodic_distances);
  EXPECT_NEAR(r.radius_of_gyration, 100.0 / std::sqrt(2.0), 0.5);
  EXPECT_NEAR(r.inner_third.dimension, 2.0, 0.05);
  EXPECT_NEAR(r.all.dimension, 2.0, 0.1) << "fit error " << r.all.fit.exponent_error;
  EXPECT_LT(r.outer_third.dimension, r.inner_third.dimension);
}

TEST(FractalDimension, StraightChainIsOne) {
  const auto chain = straight_chain(4000, Vec2(1.0, 0.0));
  const FractalDimensionResult r = fractal_dimension(chain, 0.0);
  EXPECT_NEAR(r.all.dimension, 1.0, 0.05);
  EXPECT_NEAR(r.inner_third.dimension, 1.0, 0.05);
  EXPECT_GT(r.all.error, 0.0);
}

TEST(FractalDimension, VicsekFractalIsLog5OverLog3) {
  const double exact = std::log(5.0) / std::log(3.0);  // 1.4650
  const auto set = vicsek(6);                          // 15625 disks, 729 across
  ASSERT_EQ(set.size(), 15625u);
  FractalDimensionOptions options;
  options.centres = 30;
  const FractalDimensionResult r = fractal_dimension(set, 0.0, options);
  EXPECT_EQ(r.components, 1u);
  // Tolerance 0.06: the Vicsek set is strongly lacunar, so N(r) oscillates log-periodically
  // around the power law and the fit over ~2.5 decades carries that ripple.
  EXPECT_NEAR(r.all.dimension, exact, 0.06);
  EXPECT_NEAR(r.inner_third.dimension, exact, 0.06);
}

TEST(FractalDimension, SameCentresForTheSameSeedOthersForAnother) {
  const auto set = vicsek(4);
  FractalDimensionOptions a;
  a.seed = 7;
  const auto r1 = fractal_dimension(set, 0.0, a);
  const auto r2 = fractal_dimension(set, 0.0, a);
  EXPECT_EQ(r1.all.centres, r2.all.centres);
  EXPECT_EQ(r1.all.dimension, r2.all.dimension);
  a.seed = 8;
  EXPECT_NE(fractal_dimension(set, 0.0, a).all.centres, r1.all.centres);
  // The centres are distinct and the thirds hold what they say.
  auto c = r1.all.centres;
  std::sort(c.begin(), c.end());
  EXPECT_EQ(std::unique(c.begin(), c.end()), c.end());
  for (std::uint32_t i : r1.inner_third.centres) {
    EXPECT_LE((set[i] - r1.centre_of_mass).norm(), r1.max_radius * 0.7);
  }
}

// --- periodic boundary ------------------------------------------------------------------

TEST(Unwrap, ClusterAcrossTheCornerComesOutWhole) {
  const auto set = vicsek(5);  // 243 across
  const double box = 300.0;
  const auto wrapped = shifted_and_wrapped(set, Vec2(-100.0, 250.0), box);  // crosses x = 0 and y = L
  const UnwrappedCluster un = unwrap_cluster(wrapped, box);
  EXPECT_EQ(un.components, 1u);
  EXPECT_FALSE(un.wraps_around);
  const Vec2 shift = un.position[0] - set[0];
  for (std::size_t i = 0; i < set.size(); ++i) {
    ASSERT_NEAR((un.position[i] - set[i] - shift).norm(), 0.0, 1e-9) << i;
  }
}

TEST(FractalDimension, WrappedClusterGivesTheSameAnswerAsUnwrapped) {
  const auto set = vicsek(5);
  const double box = 300.0;
  const auto wrapped = shifted_and_wrapped(set, Vec2(-100.0, 250.0), box);
  const auto plane = fractal_dimension(set, 0.0);
  const auto periodic = fractal_dimension(wrapped, box);
  EXPECT_FALSE(periodic.periodic_distances);
  EXPECT_EQ(periodic.all.centres, plane.all.centres);
  EXPECT_EQ(periodic.all.counts, plane.all.counts);
  EXPECT_NEAR(periodic.all.dimension, plane.all.dimension, 1e-12);
  EXPECT_NEAR(periodic.radius_of_gyration, plane.radius_of_gyration, 1e-9);
  // The thirds rank by distance from the centre of mass; the Vicsek set has many exact
  // ties, which round-off in the shifted frame may order differently.
  EXPECT_NEAR(periodic.inner_third.dimension, plane.inner_third.dimension, 0.02);
  EXPECT_NEAR(periodic.outer_third.dimension, plane.outer_third.dimension, 0.02);
}

TEST(FractalDimension, PeriodicModeAgreesForAClusterSmallerThanHalfTheBox) {
  const auto set = vicsek(5);  // 243 across
  const double box = 1000.0;
  const auto wrapped = shifted_and_wrapped(set, Vec2(-100.0, 950.0), box);
  FractalDimensionOptions periodic;
  periodic.distances = DistanceMode::periodic;
  const auto a = fractal_dimension(wrapped, box);
  const auto b = fractal_dimension(wrapped, box, periodic);
  EXPECT_FALSE(a.periodic_distances);
  EXPECT_TRUE(b.periodic_distances);
  EXPECT_EQ(a.radius, b.radius);
  EXPECT_EQ(a.all.counts, b.all.counts);
  EXPECT_EQ(a.outer_third.counts, b.outer_third.counts);
}

// One unwrap can serve both distance modes (what simulate and analyze do): the results are
// those of fractal_dimension() unwrapping for itself; an unwrap of another cluster is refused.
TEST(FractalDimension, AGivenUnwrapGivesTheSameResults) {
  const auto set = vicsek(4);
  const double box = 300.0;
  const auto wrapped = shifted_and_wrapped(set, Vec2(-40.0, 280.0), box);
  const UnwrappedCluster un = unwrap_cluster(wrapped, box);
  for (const DistanceMode mode : {DistanceMode::unwrapped, DistanceMode::periodic}) {
    FractalDimensionOptions options;
    options.distances = mode;
    const auto own = fractal_dimension(wrapped, box, options);
    const auto given = fractal_dimension(wrapped, un, box, options);
    EXPECT_EQ(own.periodic_distances, given.periodic_distances);
    EXPECT_EQ(own.radius_of_gyration, given.radius_of_gyration);
    EXPECT_EQ(own.radius, given.radius);
    EXPECT_EQ(own.all.counts, given.all.counts);
    EXPECT_EQ(own.inner_third.counts, given.inner_third.counts);
    EXPECT_EQ(own.outer_third.centres, given.outer_third.centres);
    EXPECT_EQ(own.all.dimension, given.all.dimension);
  }
  const std::vector<Vec2> fewer(wrapped.begin(), wrapped.end() - 1);
  EXPECT_THROW(fractal_dimension(fewer, un, box), std::invalid_argument);
}

TEST(FractalDimension, ChainLongerThanTheBoxIsStillOne) {
  // 2000 disks along a direction of slope 0.1 in a box of 500: the chain winds four times
  // around in x without touching its images (they are >= 199 apart).
  const auto chain = straight_chain(2000, Vec2(1.0, 0.1));
  const double box = 500.0;
  const auto wrapped = shifted_and_wrapped(chain, Vec2(10.0, 10.0), box);
  const UnwrappedCluster un = unwrap_cluster(wrapped, box);
  EXPECT_EQ(un.components, 1u);
  EXPECT_FALSE(un.wraps_around);
  EXPECT_NEAR((un.position.back() - un.position.front()).norm(), 1999.0, 1e-8);
  const auto plane = fractal_dimension(chain, 0.0);
  const auto periodic = fractal_dimension(wrapped, box);
  EXPECT_EQ(periodic.all.counts, plane.all.counts);
  EXPECT_NEAR(periodic.all.dimension, 1.0, 0.05);
  // Minimum-image distances would fold the chain: beyond L/2 they undercount the distance.
  EXPECT_GT(periodic.radius.back(), box / 2.0);
}

TEST(FractalDimension, RingAroundTheTorusUsesPeriodicDistances) {
  const double box = 200.0;
  std::vector<Vec2> ring;
  for (int i = 0; i < 200; ++i) ring.push_back(Vec2(0.5 + i, 50.0));
  const UnwrappedCluster un = unwrap_cluster(ring, box);
  EXPECT_TRUE(un.wraps_around);
  EXPECT_EQ(un.components, 1u);
  const auto r = fractal_dimension(ring, box);
  EXPECT_TRUE(r.periodic_distances);
  EXPECT_LE(r.radius.back(), box / 2.0);
  EXPECT_NEAR(r.all.dimension, 1.0, 0.05);
  // Every centre sees the same periodic line: no spread.
  EXPECT_NEAR(r.all.error, 0.0, 1e-12);
}

TEST(Unwrap, CountsComponentsOfAnUnconnectedSet) {
  const std::vector<Vec2> p{{0.25, 1}, {1.25, 1}, {50, 50}, {51, 50}, {99.25, 1}};
  const UnwrappedCluster un = unwrap_cluster(p, 100.0);
  EXPECT_EQ(un.components, 2u);  // {0, 1, 4} touch across x = 0; {2, 3}
  EXPECT_NEAR(un.position[4].x(), -0.75, 1e-12);
  EXPECT_NEAR((un.position[3] - un.position[2]).norm(), 1.0, 1e-12);
}

TEST(Unwrap, TinyBoxesVisitEachNeighbourCellOnce) {
  // Two cells per side: the 3x3 neighbourhood repeats cells; the walk must stay consistent.
  const std::vector<Vec2> p{{0.5, 0.5}, {1.5, 0.5}};
  const UnwrappedCluster un = unwrap_cluster(p, 2.5);
  EXPECT_EQ(un.components, 1u);
  EXPECT_NEAR((un.position[1] - un.position[0]).norm(), 1.0, 1e-12);
}

// A box of few cells per particle takes the dense grid (cells found by index), a large box
// the sparse one (cells found by hash): the same touching block of disks, at coordinates
// whose sums are exact, comes out the same in both, across the boundary of the small box.
TEST(Unwrap, DenseAndSparseGridsLiftTheSameBlock) {
  std::vector<Vec2> block;  // 6 x 6 touching disks from (6.5, 3.5)
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) block.emplace_back(6.5 + i, 3.5 + j);
  }
  const UnwrappedCluster sparse = unwrap_cluster(block, 1000.0);          // 10^6 cells for 36
  const UnwrappedCluster dense = unwrap_cluster(shifted_and_wrapped(block, Vec2(0, 0), 9.0), 9.0);  // 64 cells
  for (const UnwrappedCluster* un : {&sparse, &dense}) {
    EXPECT_EQ(un->components, 1u);
    EXPECT_FALSE(un->wraps_around);
    for (std::size_t k = 0; k < block.size(); ++k) ASSERT_EQ(un->position[k], block[k]) << k;
  }
  // The whole box filled: the block touches its own images.
  std::vector<Vec2> filled;
  for (int i = 0; i < 8; ++i) {
    for (int j = 0; j < 8; ++j) filled.emplace_back(0.5 + i, 0.5 + j);
  }
  const UnwrappedCluster torus = unwrap_cluster(filled, 8.0);
  EXPECT_EQ(torus.components, 1u);
  EXPECT_TRUE(torus.wraps_around);
}

TEST(Unwrap, FinalClusterOfARealRunIsConnected) {
  ParticleState initial = make_lattice(300, box_size_for(300, 0.05), Lattice::square);
  assign_random_velocities(initial, 3);
  Simulation sim(initial, CollisionRule::sticking);
  ASSERT_EQ(sim.aggregate(), StopReason::done);
  const ParticleState final_state = sim.state();
  const auto members = largest_cluster_members(sim.cluster_ids());
  ASSERT_EQ(members.size(), 300u);
  std::vector<Vec2> wrapped;
  for (auto i : members) wrapped.push_back(final_state.position[i]);
  const UnwrappedCluster un = unwrap_cluster(wrapped, final_state.box_size);
  EXPECT_EQ(un.components, 1u);
  EXPECT_FALSE(un.wraps_around);
  const auto r = fractal_dimension(wrapped, final_state.box_size);
  EXPECT_GT(r.all.dimension, 1.2);
  EXPECT_LT(r.all.dimension, 2.0);
}

// --- mass-radius ------------------------------------------------------------------------

TEST(MassRadius, ClusterShapesAndTheFit) {
  // Vicsek sets of levels 1..5 as separate clusters in one box: S = 5^l, Rg ∝ 3^l.
  std::vector<Vec2> positions;
  std::vector<std::uint32_t> cluster_of;
  for (int level = 1; level <= 5; ++level) {
    const std::uint32_t id = static_cast<std::uint32_t>(positions.size());
    for (const Vec2& q : vicsek(level)) {
      positions.push_back(wrap(Vec2(q + Vec2(400.0 * level, 1990.0)), 2000.0));  // crosses y = L
      cluster_of.push_back(id);
    }
  }
  const auto shapes = cluster_shapes(positions, cluster_of, 2000.0);
  ASSERT_EQ(shapes.size(), 5u);
  for (std::size_t i = 0; i + 1 < shapes.size(); ++i) {
    EXPECT_EQ(shapes[i + 1].size, shapes[i].size * 5);
    EXPECT_FALSE(shapes[i].wraps_around);
  }
  const auto mr = mass_radius_dimension(shapes, 5, 5000);
  EXPECT_EQ(mr.clusters, 5u);
  // Rg of level l tends to c 3^l only as l grows: the exact log 5 / log 3 within 0.03.
  EXPECT_NEAR(mr.dimension, std::log(5.0) / std::log(3.0), 0.03);
  EXPECT_EQ(mass_radius_dimension(shapes, 100, 1000).clusters, 2u);  // 125 and 625
  EXPECT_EQ(mr.largest_used, 3125u);
  EXPECT_EQ(mass_radius_dimension(shapes, 100, 1000).largest_used, 625u);
}

// largest_used is the largest cluster fitted: not one that wraps around the box, which the fit
// leaves out (the span of sizes a caller reports and tests is that of the fitted clusters).
TEST(MassRadius, LargestUsedLeavesOutWhatTheFitLeavesOut) {
  std::vector<ClusterShape> shapes = {{0, 60, 17.0, true}, {1, 10, 2.9, false}, {2, 12, 3.3, false},
                                      {3, 14, 4.0, false}, {4, 3, 0.0, false}};
  const auto mr = mass_radius_dimension(shapes, 10, UINT32_MAX);
  EXPECT_EQ(mr.clusters, 3u);
  EXPECT_EQ(mr.largest_used, 14u);
  EXPECT_EQ(mass_radius_dimension(shapes, 20, UINT32_MAX).largest_used, 0u);
}

// A cluster whose unwrapped positions are handed in gets the shape it would have got.
TEST(MassRadius, AGivenUnwrapGivesTheSameShapes) {
  std::vector<Vec2> positions;
  std::vector<std::uint32_t> cluster_of;
  for (int level = 1; level <= 4; ++level) {
    for (const Vec2& q : vicsek(level)) {
      positions.push_back(wrap(Vec2(q + Vec2(300.0 * level, 995.0)), 1000.0));
      cluster_of.push_back(static_cast<std::uint32_t>(level % 4));  // ids 1, 2, 3, 0
    }
  }
  const auto members = largest_cluster_members(cluster_of);
  std::vector<Vec2> wrapped;
  for (auto i : members) wrapped.push_back(positions[i]);
  const UnwrappedCluster un = unwrap_cluster(wrapped, 1000.0);
  const auto plain = cluster_shapes(positions, cluster_of, 1000.0);
  const auto given = cluster_shapes(positions, cluster_of, 1000.0, cluster_of[members.front()], un);
  ASSERT_EQ(plain.size(), given.size());
  for (std::size_t k = 0; k < plain.size(); ++k) {
    EXPECT_EQ(plain[k].cluster, given[k].cluster);
    EXPECT_EQ(plain[k].size, given[k].size);
    EXPECT_EQ(plain[k].radius_of_gyration, given[k].radius_of_gyration);
    EXPECT_EQ(plain[k].wraps_around, given[k].wraps_around);
  }
  // And the handed-in positions are what it uses: a different lift changes the result.
  UnwrappedCluster moved = un;
  moved.position.front() += Vec2(50.0, 0.0);
  const auto other = cluster_shapes(positions, cluster_of, 1000.0, cluster_of[members.front()], moved);
  EXPECT_NE(other[cluster_of[members.front()]].radius_of_gyration, plain[cluster_of[members.front()]].radius_of_gyration);
}

TEST(MassRadius, DisksOfGrowingRadiusGiveTwo) {
  std::vector<ClusterShape> shapes;
  for (double radius : {10.0, 20.0, 40.0, 80.0}) {
    const auto d = filled_disk(radius);
    Vec2 com(0, 0);
    for (const Vec2& q : d) com += q;
    com /= static_cast<double>(d.size());
    double s = 0.0;
    for (const Vec2& q : d) s += (q - com).squaredNorm();
    shapes.push_back({0, static_cast<std::uint32_t>(d.size()), std::sqrt(s / static_cast<double>(d.size())), false});
  }
  EXPECT_NEAR(mass_radius_dimension(shapes, 1, 1000000).dimension, 2.0, 0.01);
}

// --- time series ------------------------------------------------------------------------

TEST(TimeSeriesFits, RecoverExponentsInTheScalingRange) {
  // Mean size = t / 100 and energy = t^-1.26 inside the span; the rule must cut the early
  // (size < 2) and late (< 10 clusters) samples, which here break the power laws.
  const std::uint32_t n = 100000;
  std::vector<double> t, size, energy;
  std::vector<std::uint32_t> clusters;
  for (int i = 0; i <= 80; ++i) {
    const double time = i == 0 ? 0.0 : 0.01 * std::pow(10.0, 0.1 * i);
    double s = std::max(1.0, time / 100.0);
    if (s > n / 10.0) s = n;  // "the end"
    t.push_back(time);
    size.push_back(s);
    clusters.push_back(static_cast<std::uint32_t>(std::round(n / s)));
    energy.push_back(s < 2.0 ? 0.08 : std::pow(time, -1.26));
  }
  const TimeSeriesFits f = fit_time_series(t, clusters, size, energy);
  EXPECT_NEAR(f.z, 1.0, 1e-9);
  EXPECT_NEAR(f.delta, 1.26, 1e-9);
  // Span: t from 10^2.4 (first size >= 2) to 10^6 (last with 10 clusters), 3.6 decades; the
  // fit keeps 10% to 90% of it: 10^2.76 to 10^5.64, i.e. samples 10^2.8 ... 10^5.6.
  EXPECT_NEAR(std::log10(f.mean_cluster_size.x_min), 2.8, 1e-9);
  EXPECT_NEAR(std::log10(f.mean_cluster_size.x_max), 5.6, 1e-9);
  EXPECT_EQ(f.mean_cluster_size.points, 29u);
  EXPECT_EQ(f.mean_cluster_size.first, f.kinetic_energy.first);
  ScalingRangeRule whole;
  whole.lower_fraction = 0.0;
  whole.upper_fraction = 1.0;
  const TimeSeriesFits g = fit_time_series(t, clusters, size, energy, whole);
  EXPECT_NEAR(std::log10(g.mean_cluster_size.x_min), 2.4, 1e-9);
  EXPECT_NEAR(std::log10(g.mean_cluster_size.x_max), 6.0, 1e-9);
}

TEST(TimeSeriesFits, NoScalingRangeGivesAnInvalidFit) {
  const std::vector<double> t{0.0, 1.0, 2.0}, size{1.0, 1.0, 1.0}, energy{0.1, 0.1, 0.1};
  const std::vector<std::uint32_t> clusters{100, 100, 100};
  const TimeSeriesFits f = fit_time_series(t, clusters, size, energy);
  EXPECT_FALSE(f.mean_cluster_size.valid());
  EXPECT_TRUE(std::isnan(f.z));
}

}  // namespace
}  // namespace fractal
