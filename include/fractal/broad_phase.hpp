// Broad phase: a periodic grid of cells holding, for each cluster, the boxes swept by its
// bounding circles over its prediction window. Cells are sized by the clusters (about one
// per cell), never by the box. Correctness argument (DESIGN.md §3): if A and B first touch
// at t*, both are inside their swept boxes at t*, so whichever was inserted last shared a
// cell with the other when it queried, and predicted the pair over a window holding t*.
#pragma once

#include <cstdint>
#include <cmath>
#include <span>
#include <vector>

#include "fractal/archive.hpp"
#include "fractal/floor.hpp"
#include "fractal/vec.hpp"

namespace fractal {

struct Box {
  Vec2 lo;
  Vec2 hi;
};

class BroadPhase {
 public:
  static constexpr std::uint32_t kNull = UINT32_MAX;

  // An empty grid over a box of side box_size with cells of at least cell_size.
  BroadPhase(double box_size, double cell_size, std::size_t clusters);

  // Drops every entry and re-grids with a new cell size; clusters must be inserted again.
  void reset(double cell_size);

  double cell_size() const { return cell_size_; }
  std::size_t cells_per_side() const { return cells_per_side_; }

  // Records cluster c in every cell its boxes cover (boxes in world coordinates, which may
  // lie outside [0, L): cells wrap). c must not be present.
  void insert(std::uint32_t c, std::span<const Box> boxes);
  void remove(std::uint32_t c);
  bool contains(std::uint32_t c) const { return first_entry_[c] != kNull; }
  // Hints for a cluster about to be removed or re-inserted (they change nothing): the head
  // of its list of cells, and (once that has arrived) the list's first entry.
  void prefetch_head(std::uint32_t c) const { __builtin_prefetch(&first_entry_[c]); }
  void prefetch_list(std::uint32_t c) const {
    if (first_entry_[c] != kNull) __builtin_prefetch(&entries_[first_entry_[c]]);
  }

  // Appends to `out` every cluster other than `except` sharing a cell with the boxes, each
  // once, in increasing id order. Const and thread-safe: concurrent queries may run while
  // nothing is inserted. (A large cluster querying its own boxes meets itself in each of its
  // cells: skipping it keeps the list to sort short, 11 % of a re-prediction at S = 10^4.)
  void query(std::span<const Box> boxes, std::vector<std::uint32_t>& out, std::uint32_t except = kNull) const;

  // (cluster, cell) pairs listed.
  std::size_t entry_count() const { return pairs_; }

  // Frees all memory; the grid is unusable afterwards (for an engine that has finished).
  void release();

  void save(ArchiveWriter& out) const;
  // Restores a grid saved from one of the same box and cluster count.
  void load(ArchiveReader& in);

 private:
  // A cell lists its first kSlots clusters inline, so that a query or a removal reads one
  // cell in one access (at N = 10^6 each is a DRAM access; the singly linked lists these
  // replace cost one per listed cluster, in a chain). Further clusters (a dense start
  // averages 6.2 entries a cluster, about as many clusters a cell) are listed through
  // entries. 32 bytes: two cells a cache line.
  static constexpr std::uint32_t kSlots = 6;
  struct Cell {
    std::uint32_t count = 0;         // clusters listed: the slots in use, then the overflow
    std::uint32_t overflow = kNull;  // entry of the first cluster beyond the slots
    std::uint32_t slot[kSlots] = {};
  };
  // 16 bytes, in one pool with one free list, for two kinds of list: a cluster's cells
  // (linked from first_entry_) and a cell's further clusters (linked from Cell::overflow).
  // Three values an entry, so that the few cells of a small cluster (2.9 on average in a
  // dilute gas) are one entry to read when it is removed, not a chain of them.
  static constexpr std::uint32_t kValuesPerEntry = 3;
  struct Entry {
    std::uint32_t value[kValuesPerEntry];  // a cluster's list: unused ones are kNull, at the end
    std::uint32_t next;
  };
  struct CellRange {
    long x0, x1, y0, y1;  // inclusive, unwrapped cell indices
  };
  CellRange cells_of(const Box& box) const;
  std::uint32_t wrap_cell(long i) const;
  std::uint32_t new_cell_stamp();
  std::uint32_t new_entry(std::uint32_t value, std::uint32_t next);
  // Values in a cell's first overflow entry (the one being filled): its others are full.
  static std::uint32_t values_in_first_overflow(const Cell& k) { return (k.count - kSlots - 1) % kValuesPerEntry + 1; }
  // Takes the last value of a cell's overflow out (freeing the entry when it empties).
  std::uint32_t pop_overflow(Cell& k);
  void free_entry(std::uint32_t e);
  void add_to_cell(std::uint32_t cell, std::uint32_t c);
  void append_to_cluster(std::uint32_t c, std::uint32_t cell);  // to c's list of cells
  void remove_from_cell(std::uint32_t cell, std::uint32_t c);
  template <class Visit>
  void for_each_in_cell(std::uint32_t cell, Visit&& visit) const;

  double box_size_;
  double cell_size_ = 0.0;
  std::uint32_t cells_per_side_ = 1;
  std::vector<Cell> cells_;
  std::vector<std::uint32_t> cell_stamp_;  // for inserts of several boxes, which overlap
  std::vector<Entry> entries_;
  std::uint32_t free_head_ = kNull;  // the most recently freed entry
  std::size_t free_count_ = 0;
  std::size_t pairs_ = 0;            // (cluster, cell) pairs listed
  std::vector<std::uint32_t> first_entry_;  // per cluster: its cells
  std::uint32_t cell_generation_ = 0;
};

inline BroadPhase::CellRange BroadPhase::cells_of(const Box& box) const {
  CellRange r{static_cast<long>(floor_of(box.lo.x() / cell_size_)),
              static_cast<long>(floor_of(box.hi.x() / cell_size_)),
              static_cast<long>(floor_of(box.lo.y() / cell_size_)),
              static_cast<long>(floor_of(box.hi.y() / cell_size_))};
  const long n = cells_per_side_;
  if (r.x1 - r.x0 + 1 >= n) { r.x0 = 0; r.x1 = n - 1; }
  if (r.y1 - r.y0 + 1 >= n) { r.y0 = 0; r.y1 = n - 1; }
  return r;
}

inline std::uint32_t BroadPhase::wrap_cell(long i) const {
  const long n = cells_per_side_;
  long w = i % n;
  if (w < 0) w += n;
  return static_cast<std::uint32_t>(w);
}

}  // namespace fractal
