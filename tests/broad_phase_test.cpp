// Broad phase: a query finds every cluster whose boxes share a cell, across the periodic
// boundary too, each once; removal forgets a cluster completely.
#include "fractal/broad_phase.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "fractal/archive.hpp"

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

// The cells (wrapped) that a box covers in a grid of `per_side` cells of side `cell`.
std::set<long> cells_covered(const Box& b, double cell, long per_side) {
  std::set<long> out;
  const long x0 = static_cast<long>(std::floor(b.lo.x() / cell)), x1 = static_cast<long>(std::floor(b.hi.x() / cell));
  const long y0 = static_cast<long>(std::floor(b.lo.y() / cell)), y1 = static_cast<long>(std::floor(b.hi.y() / cell));
  for (long y = y0; y <= y1; ++y) {
    for (long x = x0; x <= x1; ++x) out.insert(((y % per_side + per_side) % per_side) * per_side + (x % per_side + per_side) % per_side);
  }
  return out;
}

// Many clusters crowd into few cells (more than a cell lists inline), and are inserted and
// removed in random order: every query returns exactly the clusters whose cells it shares,
// as a brute-force model of the grid says, and a saved grid loads back the same.
// A query's list (duplicates included) is made distinct through a small table up to 128
// entries, a larger one up to 2048, and by sorting beyond: each cluster once, in increasing
// id order, whichever way.
TEST(BroadPhase, ShortAndLongListsComeOutDistinctAndSorted) {
  for (const std::uint32_t k : {42u, 43u, 683u, 700u}) {  // 3k listed: 126, 129, 2049, 2100
    const std::uint32_t clusters = 2 * k;
    BroadPhase grid(40.0, 10.0, clusters);
    std::vector<std::uint32_t> ids(clusters);
    for (std::uint32_t c = 0; c < clusters; ++c) ids[c] = c;
    std::shuffle(ids.begin(), ids.end(), std::mt19937_64(k));
    for (std::uint32_t i = 0; i < clusters; ++i) {
      // The first k in cell (0, 0) alone, the others across cells (0, 0) and (1, 0).
      const Box in_one[1] = {{{2, 2}, {3, 3}}}, across[1] = {{{9, 2}, {11, 3}}};
      grid.insert(ids[i], i < k ? std::span<const Box>(in_one) : std::span<const Box>(across));
    }
    std::vector<std::uint32_t> everyone(clusters);
    for (std::uint32_t c = 0; c < clusters; ++c) everyone[c] = c;
    EXPECT_EQ(found(grid, {{1, 1}, {12, 4}}), everyone) << k;
    std::vector<std::uint32_t> out = {7, 3};  // a query appends: what was there stays
    const Box probe[1] = {{{1, 1}, {12, 4}}};
    grid.query(probe, out, ids[0]);
    EXPECT_EQ(out.size(), clusters + 1) << k;
    EXPECT_EQ(out[0], 7u);
    EXPECT_EQ(out[1], 3u);
    EXPECT_TRUE(std::is_sorted(out.begin() + 2, out.end())) << k;
    EXPECT_EQ(std::find(out.begin() + 2, out.end(), ids[0]), out.end()) << k;
  }
}

TEST(BroadPhase, CrowdedCellsAgreeWithAModelThroughInsertsRemovesAndALoad) {
  const double box = 60.0, cell = 10.0;
  const long per_side = 6;
  const std::uint32_t clusters = 80;
  BroadPhase grid(box, cell, clusters);
  std::vector<std::vector<Box>> boxes_of(clusters);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> where(-5.0, 65.0), size(0.0, 14.0);
  const auto random_box = [&] {
    const Vec2 lo(where(rng), where(rng));
    return Box{lo, lo + Vec2(size(rng), size(rng))};
  };
  const auto check = [&](const BroadPhase& g) {
    for (int q = 0; q < 20; ++q) {
      const Box probe = random_box();
      const std::set<long> probed = cells_covered(probe, cell, per_side);
      std::vector<std::uint32_t> expected;
      for (std::uint32_t c = 0; c < clusters; ++c) {
        bool shares = false;
        for (const Box& b : boxes_of[c]) {
          for (const long k : cells_covered(b, cell, per_side)) shares = shares || probed.count(k) != 0;
        }
        if (shares) expected.push_back(c);
      }
      std::vector<std::uint32_t> out;
      const Box probes[1] = {probe};
      g.query(probes, out);
      ASSERT_EQ(out, expected);
    }
  };
  std::size_t most_in_a_cell = 0;
  for (int step = 0; step < 600; ++step) {
    const auto c = static_cast<std::uint32_t>(rng() % clusters);
    if (grid.contains(c)) {
      grid.remove(c);
      boxes_of[c].clear();
    } else {
      boxes_of[c] = {random_box()};
      if (rng() % 3 == 0) boxes_of[c].push_back(random_box());  // two boxes, maybe overlapping
      grid.insert(c, boxes_of[c]);
    }
    std::size_t pairs = 0;
    std::vector<std::size_t> per_cell(static_cast<std::size_t>(per_side * per_side), 0);
    for (std::uint32_t k = 0; k < clusters; ++k) {
      std::set<long> covered;
      for (const Box& b : boxes_of[k]) {
        for (const long cc : cells_covered(b, cell, per_side)) covered.insert(cc);
      }
      pairs += covered.size();
      for (const long cc : covered) most_in_a_cell = std::max(most_in_a_cell, ++per_cell[static_cast<std::size_t>(cc)]);
    }
    ASSERT_EQ(grid.entry_count(), pairs);
    if (step % 50 == 0) check(grid);
  }
  EXPECT_GT(most_in_a_cell, 10u);  // cells overflowed their inline slots
  check(grid);

  ArchiveWriter out;
  grid.save(out);
  BroadPhase loaded(box, cell, clusters);
  ArchiveReader in(out.bytes());
  loaded.load(in);
  EXPECT_EQ(loaded.entry_count(), grid.entry_count());
  check(loaded);
  for (std::uint32_t c = 0; c < clusters; ++c) {
    if (loaded.contains(c)) loaded.remove(c);
  }
  EXPECT_EQ(loaded.entry_count(), 0u);

  // A damaged copy (one byte of the cells changed at a time) loads as an error or as a grid
  // that still holds together; it never hangs or reads out of bounds.
  std::string bytes = out.bytes();
  int refused = 0;
  for (std::size_t at = 24; at < 24 + 36 * 16 && at < bytes.size(); at += 7) {
    std::string damaged = bytes;
    damaged[at] = static_cast<char>(damaged[at] ^ 0x5A);
    BroadPhase g(box, cell, clusters);
    ArchiveReader r(damaged);
    try {
      g.load(r);
    } catch (const ArchiveError&) {
      ++refused;
    }
  }
  EXPECT_GT(refused, 0);
}

}  // namespace
}  // namespace fractal
