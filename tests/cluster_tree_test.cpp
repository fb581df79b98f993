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
  ClusterForest forest(n);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-50, 50);
  for (std::uint32_t p = 0; p < n; ++p) forest.set_offset(p, {u(rng), u(rng)});
  std::uint32_t root = 0;
  for (std::uint32_t p = 1; p < n; ++p) root = forest.merge(root, p, Vec2::Zero());
  forest.validate(root);
  std::vector<std::uint32_t> leaves;
  forest.collect_leaves(root, leaves);
  std::sort(leaves.begin(), leaves.end());
  ASSERT_EQ(leaves.size(), n);
  for (std::uint32_t p = 0; p < n; ++p) EXPECT_EQ(leaves[p], p);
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
