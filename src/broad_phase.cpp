// Periodic cell grid with intrusive singly linked lists per cell; entries live in one pool
// and are recycled, so insertion and removal allocate nothing once the pool has grown.
#include "fractal/broad_phase.hpp"
#include "fractal/release_pages.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace fractal {

namespace {
// A grid finer than this many cells per side is never useful and would cost memory.
constexpr double kMaxCellsPerSide = 32768.0;
// Entries reserved per cluster up front. Reserved pages cost no memory until written, but a
// vector that grows holds its old and its new copy at once: at N = 10^5 the pool peaks at
// 2.9 (nu = 0.0078), 3.7 (0.078) and 6.2 (0.78) entries per cluster, so growing it by
// doubling added up to 40 MB to the peak of an N = 10^6 run.
constexpr std::size_t kReservedEntriesPerCluster = 8;
}  // namespace

BroadPhase::BroadPhase(double box_size, double cell_size, std::size_t clusters)
    : box_size_(box_size), first_entry_(clusters, kNull) {
  reset(cell_size);
}

void BroadPhase::reset(double cell_size) {
  const double per_side = std::clamp(std::floor(box_size_ / cell_size), 1.0, kMaxCellsPerSide);
  cells_per_side_ = static_cast<std::uint32_t>(per_side);
  cell_size_ = box_size_ / per_side;
  const std::size_t cells = static_cast<std::size_t>(cells_per_side_) * cells_per_side_;
  // Fresh arrays, not cleared ones: a cleared vector keeps every page it ever touched, and
  // the first grid of a dense start (6.2 entries a cluster) would stay resident to the end.
  cell_head_ = std::vector<std::uint32_t>(cells, kNull);
  cell_stamp_ = std::vector<std::uint32_t>(cells, 0);
  cell_generation_ = 0;
  free_storage(entries_);
  entries_.reserve(kReservedEntriesPerCluster * first_entry_.size());
  free_head_ = kNull;
  free_count_ = 0;
  std::fill(first_entry_.begin(), first_entry_.end(), kNull);
}

void BroadPhase::release() {
  free_storage(cell_head_);
  free_storage(cell_stamp_);
  free_storage(entries_);
  free_head_ = kNull;
  free_count_ = 0;
  free_storage(first_entry_);
  cells_per_side_ = 0;
}

std::uint32_t BroadPhase::new_cell_stamp() {
  if (++cell_generation_ == 0) {  // wrapped: clear so that old stamps cannot match
    std::fill(cell_stamp_.begin(), cell_stamp_.end(), 0);
    cell_generation_ = 1;
  }
  return cell_generation_;
}

void BroadPhase::query(std::span<const Box> boxes, std::vector<std::uint32_t>& out, std::uint32_t except) const {
  const std::size_t first = out.size();
  const auto list_cell = [&](std::uint32_t cell) {
    for (std::uint32_t e = cell_head_[cell]; e != kNull; e = entries_[e].next_in_cell) {
      if (entries_[e].cluster != except) out.push_back(entries_[e].cluster);
    }
  };
  const auto for_each_cell = [&](auto&& visit) {
    for (const Box& box : boxes) {
      const CellRange r = cells_of(box);
      for (long iy = r.y0; iy <= r.y1; ++iy) {
        const std::uint32_t row = wrap_cell(iy) * cells_per_side_;
        for (long ix = r.x0; ix <= r.x1; ++ix) visit(row + wrap_cell(ix));
      }
    }
  };
  if (boxes.size() == 1) {
    for_each_cell(list_cell);
  } else {
    // A large cluster's swept boxes (one per tree node about a cell wide) overlap: each cell
    // is listed once, so the sort below sees each entry once, not once per covering box.
    thread_local std::vector<std::uint32_t> cells;
    cells.clear();
    for_each_cell([&](std::uint32_t cell) { cells.push_back(cell); });
    std::sort(cells.begin(), cells.end());
    cells.erase(std::unique(cells.begin(), cells.end()), cells.end());
    for (const std::uint32_t cell : cells) list_cell(cell);
  }
  // A cluster in several of the cells is listed once.
  std::sort(out.begin() + static_cast<std::ptrdiff_t>(first), out.end());
  out.erase(std::unique(out.begin() + static_cast<std::ptrdiff_t>(first), out.end()), out.end());
}

void BroadPhase::insert(std::uint32_t c, std::span<const Box> boxes) {
  const std::uint32_t stamp = new_cell_stamp();
  for (const Box& box : boxes) {
    const CellRange r = cells_of(box);
    for (long iy = r.y0; iy <= r.y1; ++iy) {
      const std::uint32_t row = wrap_cell(iy) * cells_per_side_;
      for (long ix = r.x0; ix <= r.x1; ++ix) {
        const std::uint32_t cell = row + wrap_cell(ix);
        if (cell_stamp_[cell] == stamp) continue;
        cell_stamp_[cell] = stamp;
        std::uint32_t e;
        if (free_head_ != kNull) {
          e = free_head_;
          free_head_ = entries_[e].next_of_cluster;
          --free_count_;
        } else {
          e = static_cast<std::uint32_t>(entries_.size());
          entries_.emplace_back();
        }
        const std::uint32_t head = cell_head_[cell];
        entries_[e] = {c, cell, head, first_entry_[c]};
        cell_head_[cell] = e;
        first_entry_[c] = e;
      }
    }
  }
}

void BroadPhase::remove(std::uint32_t c) {
  std::uint32_t e = first_entry_[c];
  while (e != kNull) {
    Entry& entry = entries_[e];
    std::uint32_t* link = &cell_head_[entry.cell];
    while (*link != e) {
      if (*link == kNull) throw std::logic_error("broad phase: an entry is missing from its cell's list");
      link = &entries_[*link].next_in_cell;
    }
    *link = entry.next_in_cell;
    const std::uint32_t next = entry.next_of_cluster;
    entry.next_of_cluster = free_head_;
    free_head_ = e;
    ++free_count_;
    e = next;
  }
  first_entry_[c] = kNull;
}

void BroadPhase::save(ArchiveWriter& out) const {
  out.value(cell_size_);
  out.value(cells_per_side_);
  out.value(cell_generation_);
  out.vector(cell_head_);
  out.vector(cell_stamp_);
  out.vector(entries_);
  out.value(free_head_);
  out.value<std::uint64_t>(free_count_);
  out.vector(first_entry_);
}

void BroadPhase::load(ArchiveReader& in) {
  const std::size_t clusters = first_entry_.size();
  in.value(cell_size_);
  in.value(cells_per_side_);
  in.value(cell_generation_);
  in.vector(cell_head_);
  in.vector(cell_stamp_);
  in.vector(entries_);
  in.value(free_head_);
  free_count_ = static_cast<std::size_t>(in.value<std::uint64_t>());
  in.vector(first_entry_);
  const std::size_t cells = static_cast<std::size_t>(cells_per_side_) * cells_per_side_;
  if (cells_per_side_ == 0 || cell_head_.size() != cells || cell_stamp_.size() != cells ||
      first_entry_.size() != clusters || !(cell_size_ > 0.0))
    throw ArchiveError("broad phase: inconsistent grid");
  auto bad = [&](std::uint32_t e) { return e != kNull && e >= entries_.size(); };
  for (const std::uint32_t e : cell_head_) if (bad(e)) throw ArchiveError("broad phase: bad cell entry");
  for (const std::uint32_t e : first_entry_) if (bad(e)) throw ArchiveError("broad phase: bad cluster entry");
  // The free list must hold exactly free_count_ entries and end: a loop would hang insert().
  if (free_count_ > entries_.size()) throw ArchiveError("broad phase: bad free list");
  std::size_t free_seen = 0;
  for (std::uint32_t e = free_head_; e != kNull; e = entries_[e].next_of_cluster) {
    if (bad(e) || ++free_seen > free_count_) throw ArchiveError("broad phase: bad free list");
  }
  if (free_seen != free_count_) throw ArchiveError("broad phase: bad free list");
  for (const Entry& e : entries_) {
    if (bad(e.next_in_cell) || bad(e.next_of_cluster) || e.cell >= cells || e.cluster >= clusters)
      throw ArchiveError("broad phase: bad entry");
  }
}

}  // namespace fractal
