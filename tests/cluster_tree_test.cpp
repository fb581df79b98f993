// Cluster trees: enclosure, bookkeeping and logarithmic height after merges in the orders
// aggregation produces (monomers one by one, equal halves, a straight chain).
#include "fractal/cluster_tree.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>

namespace fractal {
namespace {

// A forest of n particles at uniform random offsets in [-extent, extent]^2.
ClusterForest random_forest(std::size_t n, std::uint64_t seed, double extent) {
  ClusterForest forest(n);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-extent, extent);
  for (std::uint32_t p = 0; p < n; ++p) forest.set_offset(p, {u(rng), u(rng)});
  return forest;
}

// The leaves below root are exactly the particles 0 .. n-1.
void expect_all_leaves(const ClusterForest& forest, std::uint32_t root, std::size_t n) {
  std::vector<std::uint32_t> leaves;
  forest.collect_leaves(root, leaves);
  std::sort(leaves.begin(), leaves.end());
  ASSERT_EQ(leaves.size(), n);
  for (std::uint32_t p = 0; p < n; ++p) EXPECT_EQ(leaves[p], p);
}

TEST(Enclose, ContainsBothCircles) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-10, 10), r(0.1, 5);
  for (int i = 0; i < 1000; ++i) {
    const Circle a{{u(rng), u(rng)}, r(rng)}, b{{u(rng), u(rng)}, r(rng)};
    const Circle c = enclose(a, b);
    EXPECT_LE((a.centre - c.centre).norm() + a.radius, c.radius);
    EXPECT_LE((b.centre - c.centre).norm() + b.radius, c.radius);
    const double tight = std::max({a.radius, b.radius, 0.5 * ((a.centre - b.centre).norm() + a.radius + b.radius)});
    EXPECT_LE(c.radius, tight + 1e-8);
  }
}

TEST(ClusterForest, MergingMonomersOneByOneKeepsTheTreeShallow) {
  const std::size_t n = 4096;
  ClusterForest forest = random_forest(n, 11, 50.0);
  std::uint32_t root = 0;
  for (std::uint32_t p = 1; p < n; ++p) root = forest.merge(root, p, Vec2::Zero());
  forest.validate(root);
  expect_all_leaves(forest, root, n);
  EXPECT_LE(forest.node(root).height, 2 * static_cast<int>(std::log2(n)) + 2);
}

TEST(ClusterForest, StraightChainStaysBalanced) {
  const std::size_t n = 2048;
  ClusterForest forest(n);
  for (std::uint32_t p = 0; p < n; ++p) forest.set_offset(p, {static_cast<double>(p), 0.0});
  std::uint32_t root = 0;
  for (std::uint32_t p = 1; p < n; ++p) root = forest.merge(root, p, Vec2::Zero());
  forest.validate(root);
  EXPECT_LE(forest.node(root).height, 2 * static_cast<int>(std::log2(n)) + 2);
  EXPECT_NEAR(forest.node(root).radius, 0.5 * (n - 1) + 0.5, 1.0);
}

TEST(ClusterForest, MergeTranslatesTheSmallerTree) {
  ClusterForest forest(4);
  forest.set_offset(0, {0, 0});
  forest.set_offset(1, {1, 0});
  forest.set_offset(2, {0, 0});
  forest.set_offset(3, {0, 1});
  const std::uint32_t a = forest.merge(0, 1, Vec2::Zero());
  const std::uint32_t b = forest.merge(2, 3, Vec2::Zero());
  const std::uint32_t root = forest.merge(a, b, Vec2(5, 5));
  forest.validate(root);
  EXPECT_EQ(forest.offset(2), Vec2(5, 5));
  EXPECT_EQ(forest.offset(3), Vec2(5, 6));
  EXPECT_EQ(forest.offset(1), Vec2(1, 0));
}

TEST(ClusterForest, HierarchicalMergesOfEqualHalves) {
  const std::size_t n = 1024;
  ClusterForest forest(n);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0, 30);
  std::vector<std::uint32_t> roots(n);
  for (std::uint32_t p = 0; p < n; ++p) {
    forest.set_offset(p, {u(rng), u(rng)});
    roots[p] = p;
  }
  while (roots.size() > 1) {
    std::vector<std::uint32_t> next;
    for (std::size_t i = 0; i + 1 < roots.size(); i += 2) next.push_back(forest.merge(roots[i], roots[i + 1], {0.1, 0.2}));
    roots = next;
  }
  forest.validate(roots[0]);
  EXPECT_LE(forest.node(roots[0]).height, 2 * static_cast<int>(std::log2(n)) + 2);
}

// A tree no taller than the one it merges into goes in whole: its internal nodes stay as
// they were (translated), one new parent joins it in, and the merged tree keeps every leaf
// at its translated offset. Many small trees merged into a large one keep it shallow.
TEST(ClusterForest, SmallerTreesGoInWhole) {
  const std::size_t n = 4096;
  ClusterForest forest = random_forest(n, 7, 40.0);
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-40, 40);
  std::uint32_t big = 0;
  for (std::uint32_t p = 1; p < 256; ++p) big = forest.merge(big, p, Vec2::Zero());
  std::uint32_t next = 256;
  while (next < n) {
    const std::uint32_t size = std::min<std::uint32_t>(1 + next % 13, static_cast<std::uint32_t>(n) - next);
    std::uint32_t small = next;
    for (std::uint32_t p = next + 1; p < next + size; ++p) small = forest.merge(small, p, Vec2::Zero());
    const Vec2 shift(u(rng), u(rng));
    std::vector<Vec2> before;
    for (std::uint32_t p = next; p < next + size; ++p) before.push_back(forest.offset(p));
    const bool whole = !forest.is_leaf(small);
    const ClusterForest::Node inner = forest.node(small);
    const std::size_t nodes = forest.node_count();
    big = forest.merge(big, small, shift);
    for (std::uint32_t p = next; p < next + size; ++p) ASSERT_EQ(forest.offset(p), Vec2(before[p - next] + shift));
    if (whole) {
      // Unchanged below, moved by the shift, one parent more.
      EXPECT_EQ(forest.node(small).child1, inner.child1);
      EXPECT_EQ(forest.node(small).child2, inner.child2);
      EXPECT_EQ(forest.node(small).height, inner.height);
      EXPECT_EQ(forest.node(small).centre, Vec2(Vec2(inner.centre) + shift));
      EXPECT_NE(forest.node(small).parent, ClusterForest::kNull);
      EXPECT_LE(forest.node_count(), nodes + 1);
    }
    next += size;
  }
  forest.validate(big);
  expect_all_leaves(forest, big, n);
  EXPECT_LE(forest.node(big).height, 2 * static_cast<int>(std::log2(n)) + 2);
}

// A rebuild keeps the leaves, encloses them, is balanced, reuses exactly the tree's internal
// ids (in depth-first pre-order, ascending), leaves other trees alone, and the tree goes on
// taking merges.
TEST(ClusterForest, RebuildIsBalancedAndLaidOutDepthFirst) {
  const std::size_t n = 3000;
  ClusterForest forest(n);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-40, 40);
  for (std::uint32_t p = 0; p < n; ++p) forest.set_offset(p, {u(rng), 0.2 * u(rng)});
  std::uint32_t root = 0, other = 2000;
  for (std::uint32_t p = 1; p < 2000; ++p) root = forest.merge(root, p, Vec2::Zero());
  for (std::uint32_t p = 2001; p < n; ++p) other = forest.merge(other, p, Vec2::Zero());
  std::vector<std::uint32_t> ids_before;
  for (std::uint32_t k = 0; k < forest.node_count(); ++k) {
    if (!forest.is_leaf(k)) {
      std::uint32_t top = k;
      while (forest.node(top).parent != ClusterForest::kNull) top = forest.node(top).parent;
      if (top == root) ids_before.push_back(k);
    }
  }
  const ClusterForest::Node other_root = forest.node(other);
  root = forest.rebuild(root);
  forest.validate(root);
  forest.validate(other);
  EXPECT_EQ(forest.node(other).centre, other_root.centre);
  EXPECT_EQ(forest.node(root).height, 11);  // ceil(log2 2000)
  std::vector<std::uint32_t> leaves;
  forest.collect_leaves(root, leaves);
  std::sort(leaves.begin(), leaves.end());
  ASSERT_EQ(leaves.size(), 2000u);
  for (std::uint32_t p = 0; p < 2000; ++p) ASSERT_EQ(leaves[p], p);
  std::vector<std::uint32_t> preorder, stack{root};
  while (!stack.empty()) {
    const std::uint32_t k = stack.back();
    stack.pop_back();
    if (forest.is_leaf(k)) continue;
    preorder.push_back(k);
    stack.push_back(forest.node(k).child2);
    stack.push_back(forest.node(k).child1);
  }
  EXPECT_TRUE(std::is_sorted(preorder.begin(), preorder.end()));
  std::sort(preorder.begin(), preorder.end());
  EXPECT_EQ(preorder, ids_before);
  EXPECT_THROW(forest.rebuild(forest.node(root).child1), std::logic_error);  // not a root
  const std::uint32_t again = forest.rebuild(root);  // the same tree once more
  EXPECT_EQ(again, root);
  forest.validate(again);
  root = forest.merge(root, other, Vec2(1.0, 2.0));
  forest.validate(root);
  EXPECT_LE(forest.node(root).height, 14);
  root = forest.rebuild(root);
  forest.validate(root);
  EXPECT_EQ(forest.node(root).height, 12);  // ceil(log2 3000)
}

}  // namespace
}  // namespace fractal
