// Broad phase: a query finds every cluster whose boxes share a cell, across the periodic
// boundary too, each once; removal forgets a cluster completely.
#include "fractal/broad_phase.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

namespace fractal {
namespace {

std::vector<std::uint32_t> found(BroadPhase& grid, const Box& box) {
  std::vector<std::uint32_t> out;
  const Box boxes[1] = {box};
  grid.query(boxes, out);
  EXPECT_TRUE(std::is_sorted(out.begin(), out.end()));
  EXPECT_EQ(std::adjacent_find(out.begin(), out.end()), out.end());  // each once
  return out;
}

TEST(BroadPhase, FindsNeighboursAndNotFarClusters) {
  BroadPhase grid(100.0, 10.0, 3);
  const Box a[1] = {{{1, 1}, {2, 2}}}, b[1] = {{{5, 5}, {6, 6}}}, c[1] = {{{55, 55}, {56, 56}}};
  grid.insert(0, a);
  grid.insert(1, b);
  grid.insert(2, c);
  EXPECT_EQ(found(grid, {{0, 0}, {3, 3}}), (std::vector<std::uint32_t>{0, 1}));
  EXPECT_EQ(found(grid, {{50, 50}, {51, 51}}), (std::vector<std::uint32_t>{2}));
}

TEST(BroadPhase, AQueryCanLeaveOneClusterOut) {
  BroadPhase grid(100.0, 10.0, 3);
  const Box big[1] = {{{1, 1}, {38, 38}}}, small[1] = {{{5, 5}, {6, 6}}};
  grid.insert(0, big);
  grid.insert(1, small);
  std::vector<std::uint32_t> out;
  grid.query(big, out, 0);
  EXPECT_EQ(out, (std::vector<std::uint32_t>{1}));
  out.clear();
  grid.query(big, out, 1);
  EXPECT_EQ(out, (std::vector<std::uint32_t>{0}));
}

TEST(BroadPhase, WrapsAcrossTheBoundary) {
  BroadPhase grid(100.0, 10.0, 2);
  const Box near_right[1] = {{{99, 50}, {101, 51}}};  // sticks out past x = L
  const Box near_left[1] = {{{0.5, 50}, {1.5, 51}}};
  grid.insert(0, near_right);
  grid.insert(1, near_left);
  EXPECT_EQ(found(grid, {{-1, 49}, {0.2, 50.5}}), (std::vector<std::uint32_t>{0, 1}));
  EXPECT_EQ(found(grid, {{199.5, 150}, {199.9, 150.5}}), (std::vector<std::uint32_t>{0}));  // an image
}

TEST(BroadPhase, BoxLargerThanTheGridCoversEveryCellOnce) {
  BroadPhase grid(100.0, 10.0, 2);
  const Box huge[2] = {{{-300, -300}, {300, 300}}, {{10, 10}, {20, 20}}};
  grid.insert(0, huge);
  EXPECT_EQ(grid.entry_count(), 100u);
  EXPECT_EQ(found(grid, {{77, 12}, {78, 13}}), (std::vector<std::uint32_t>{0}));
}

TEST(BroadPhase, RemoveForgetsTheCluster) {
  BroadPhase grid(100.0, 10.0, 2);
  const Box a[1] = {{{1, 1}, {25, 25}}};
  grid.insert(0, a);
  grid.insert(1, a);
  grid.remove(0);
  EXPECT_FALSE(grid.contains(0));
  EXPECT_EQ(found(grid, {{0, 0}, {30, 30}}), (std::vector<std::uint32_t>{1}));
  grid.reset(20.0);
  EXPECT_EQ(grid.entry_count(), 0u);
  EXPECT_TRUE(found(grid, {{0, 0}, {99, 99}}).empty());
}

}  // namespace
}  // namespace fractal
