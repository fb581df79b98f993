// Periodic cell grid whose cells list their first clusters inline; a cluster's cells and a
// full cell's further clusters are lists of entries in one pool, recycled, so insertion and
// removal allocate nothing once the pool has grown.
#include "fractal/broad_phase.hpp"
#include "fractal/release_pages.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <iterator>
#include <stdexcept>
#include <utility>

namespace fractal {

namespace {
// A grid finer than this many cells per side is never useful and would cost memory.
constexpr double kMaxCellsPerSide = 32768.0;
// Entries reserved per cluster up front. Reserved pages cost no memory until written, but a
// vector that grows holds its old and its new copy at once: at N = 10^5 the pool peaks at
// 2.9 (nu = 0.0078), 3.7 (0.078) and 6.2 (0.78) entries per cluster, so growing it by
// doubling added up to 40 MB to the peak of an N = 10^6 run.
constexpr std::size_t kReservedEntriesPerCluster = 8;

// Lists of clusters (or cells) that a query gathers hold duplicates, and leave sorted and
// distinct. A short list goes through a table on the stack of twice its size, each new value
// inserted in order; a medium one through a larger table, its distinct values then sorted;
// a long one is sorted whole. In a dense aggregation a small cluster's query lists 43
// clusters, 16 distinct, on average: sorting them all took 5.6 % of the run (bench/RESULTS.md).
constexpr std::size_t kShortList = 128;
constexpr std::size_t kMediumList = 2048;
constexpr std::uint32_t kEmpty = UINT32_MAX;  // neither a cluster (BroadPhase::kNull) nor a cell

// The values met so far, in a table of Slots entries (a power of two, at least twice the
// values it will hold): insert() says whether a value is new.
template <std::size_t Slots>
class SeenTable {
 public:
  SeenTable() { std::fill(std::begin(slot_), std::end(slot_), kEmpty); }
  bool insert(std::uint32_t value) {
    std::uint32_t h = (value * 2654435761u) >> (32 - std::countr_zero(Slots));
    while (slot_[h] != kEmpty && slot_[h] != value) h = (h + 1) & (Slots - 1);
    if (slot_[h] == value) return false;
    slot_[h] = value;
    return true;
  }

 private:
  static_assert((Slots & (Slots - 1)) == 0);
  std::uint32_t slot_[Slots];
};

// Leaves each value of v[first, end) once, in increasing order.
void keep_distinct(std::vector<std::uint32_t>& v, std::size_t first) {
  const std::size_t count = v.size() - first;
  const auto from = v.begin() + static_cast<std::ptrdiff_t>(first);
  if (count <= kShortList) {
    std::uint32_t listed[kShortList];
    std::copy(from, v.end(), listed);
    v.resize(first);
    SeenTable<2 * kShortList> seen;
    for (std::size_t i = 0; i < count; ++i) {
      const std::uint32_t c = listed[i];
      if (!seen.insert(c)) continue;
      std::size_t k = v.size();
      v.push_back(c);
      for (; k > first && v[k - 1] > c; --k) v[k] = v[k - 1];
      v[k] = c;
    }
  } else if (count <= kMediumList) {
    SeenTable<2 * kMediumList> seen;
    std::size_t kept = first;
    for (std::size_t i = first; i < v.size(); ++i) {
      if (seen.insert(v[i])) v[kept++] = v[i];
    }
    v.resize(kept);
    std::sort(v.begin() + static_cast<std::ptrdiff_t>(first), v.end());
  } else {
    std::sort(from, v.end());
    v.erase(std::unique(v.begin() + static_cast<std::ptrdiff_t>(first), v.end()), v.end());
  }
}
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
  cells_ = std::vector<Cell>(cells);
  cell_stamp_ = std::vector<std::uint32_t>(cells, 0);
  cell_generation_ = 0;
  free_storage(entries_);
  entries_.reserve(kReservedEntriesPerCluster * first_entry_.size());
  free_head_ = kNull;
  free_count_ = 0;
  pairs_ = 0;
  std::fill(first_entry_.begin(), first_entry_.end(), kNull);
}

void BroadPhase::release() {
  free_storage(cells_);
  free_storage(cell_stamp_);
  free_storage(entries_);
  free_head_ = kNull;
  free_count_ = 0;
  pairs_ = 0;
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

std::uint32_t BroadPhase::new_entry(std::uint32_t value, std::uint32_t next) {
  std::uint32_t e;
  if (free_head_ != kNull) {
    e = free_head_;
    free_head_ = entries_[e].next;
    --free_count_;
  } else {
    e = static_cast<std::uint32_t>(entries_.size());
    entries_.emplace_back();
  }
  entries_[e] = {{value, kNull, kNull}, next};
  return e;
}

void BroadPhase::free_entry(std::uint32_t e) {
  entries_[e].next = free_head_;
  free_head_ = e;
  ++free_count_;
}

template <class Visit>
void BroadPhase::for_each_in_cell(std::uint32_t cell, Visit&& visit) const {
  const Cell& k = cells_[cell];
  const std::uint32_t inline_count = std::min(k.count, kSlots);
  for (std::uint32_t s = 0; s < inline_count; ++s) visit(k.slot[s]);
  if (k.overflow == kNull) return;
  std::uint32_t values = values_in_first_overflow(k);
  for (std::uint32_t e = k.overflow; e != kNull; e = entries_[e].next, values = kValuesPerEntry) {
    for (std::uint32_t v = 0; v < values; ++v) visit(entries_[e].value[v]);
  }
}

std::uint32_t BroadPhase::pop_overflow(Cell& k) {
  const std::uint32_t e = k.overflow;
  const std::uint32_t last = values_in_first_overflow(k) - 1;
  const std::uint32_t value = entries_[e].value[last];
  if (last == 0) {
    k.overflow = entries_[e].next;
    free_entry(e);
  }
  --k.count;
  return value;
}

void BroadPhase::add_to_cell(std::uint32_t cell, std::uint32_t c) {
  Cell& k = cells_[cell];
  if (k.count < kSlots) {
    k.slot[k.count] = c;
  } else if (const std::uint32_t filled = k.overflow != kNull ? values_in_first_overflow(k) : kValuesPerEntry;
             filled < kValuesPerEntry) {
    entries_[k.overflow].value[filled] = c;
  } else {
    k.overflow = new_entry(c, k.overflow);
  }
  ++k.count;
}

void BroadPhase::append_to_cluster(std::uint32_t c, std::uint32_t cell) {
  const std::uint32_t head = first_entry_[c];
  if (head != kNull) {
    for (std::uint32_t& v : entries_[head].value) {  // the first entry fills from the front
      if (v == kNull) {
        v = cell;
        return;
      }
    }
  }
  first_entry_[c] = new_entry(cell, head);
}

void BroadPhase::remove_from_cell(std::uint32_t cell, std::uint32_t c) {
  Cell& k = cells_[cell];
  // c's place is taken by the last cluster listed (the overflow's, or the last slot's).
  const std::uint32_t inline_count = std::min(k.count, kSlots);
  for (std::uint32_t s = 0; s < inline_count; ++s) {
    if (k.slot[s] != c) continue;
    if (k.overflow != kNull) {
      k.slot[s] = pop_overflow(k);
    } else {
      k.slot[s] = k.slot[inline_count - 1];
      --k.count;
    }
    return;
  }
  std::uint32_t values = k.overflow != kNull ? values_in_first_overflow(k) : 0;
  for (std::uint32_t e = k.overflow; e != kNull; e = entries_[e].next, values = kValuesPerEntry) {
    for (std::uint32_t v = 0; v < values; ++v) {
      if (entries_[e].value[v] != c) continue;
      const std::uint32_t last = pop_overflow(k);
      // last == c: c was the last value (its entry, if that emptied, is freed); else last
      // takes c's place.
      if (last != c) entries_[e].value[v] = last;
      return;
    }
  }
  throw std::logic_error("broad phase: a cluster is missing from its cell");
}

void BroadPhase::query(std::span<const Box> boxes, std::vector<std::uint32_t>& out, std::uint32_t except) const {
  const std::size_t first = out.size();
  const auto list_cell = [&](std::uint32_t cell) {
    for_each_in_cell(cell, [&](std::uint32_t c) {
      if (c != except) out.push_back(c);
    });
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
  // The cells are listed first and fetched together, then read.
  thread_local std::vector<std::uint32_t> cells;
  cells.clear();
  for_each_cell([&](std::uint32_t cell) {
    __builtin_prefetch(&cells_[cell]);
    cells.push_back(cell);
  });
  if (boxes.size() > 1) {
    // A large cluster's swept boxes (one per tree node about a cell wide) overlap: each cell
    // is listed once, so the list below holds each entry once per cell, not once per box.
    keep_distinct(cells, 0);
  }
  for (const std::uint32_t cell : cells) list_cell(cell);
  // A cluster in several of the cells is listed once.
  keep_distinct(out, first);
}

void BroadPhase::insert(std::uint32_t c, std::span<const Box> boxes) {
  // One box covers distinct cells (cells_of clamps a range to the grid); several may overlap.
  const bool dedupe = boxes.size() > 1;
  const std::uint32_t stamp = dedupe ? new_cell_stamp() : 0;
  for (const Box& box : boxes) {
    const CellRange r = cells_of(box);
    for (long iy = r.y0; iy <= r.y1; ++iy) {
      const std::uint32_t row = wrap_cell(iy) * cells_per_side_;
      for (long ix = r.x0; ix <= r.x1; ++ix) {
        const std::uint32_t cell = row + wrap_cell(ix);
        if (dedupe) {
          if (cell_stamp_[cell] == stamp) continue;
          cell_stamp_[cell] = stamp;
        }
        add_to_cell(cell, c);
        append_to_cluster(c, cell);
        ++pairs_;
      }
    }
  }
}

void BroadPhase::remove(std::uint32_t c) {
  std::uint32_t e = first_entry_[c];
  while (e != kNull) {
    const Entry entry = entries_[e];
    for (const std::uint32_t cell : entry.value) {
      if (cell != kNull) __builtin_prefetch(&cells_[cell]);  // fetched together, then changed
    }
    for (const std::uint32_t cell : entry.value) {
      if (cell == kNull) continue;
      remove_from_cell(cell, c);
      --pairs_;
    }
    free_entry(e);
    e = entry.next;
  }
  first_entry_[c] = kNull;
}

void BroadPhase::save(ArchiveWriter& out) const {
  out.value(cell_size_);
  out.value(cells_per_side_);
  out.value(cell_generation_);
  out.vector(cells_);
  out.vector(cell_stamp_);
  out.vector(entries_);
  out.value(free_head_);
  out.value<std::uint64_t>(free_count_);
  out.value<std::uint64_t>(pairs_);
  out.vector(first_entry_);
}

void BroadPhase::load(ArchiveReader& in) {
  const std::size_t clusters = first_entry_.size();
  in.value(cell_size_);
  in.value(cells_per_side_);
  in.value(cell_generation_);
  in.vector(cells_);
  in.vector(cell_stamp_);
  in.vector(entries_);
  in.value(free_head_);
  free_count_ = static_cast<std::size_t>(in.value<std::uint64_t>());
  pairs_ = static_cast<std::size_t>(in.value<std::uint64_t>());
  in.vector(first_entry_);
  const std::size_t cells = static_cast<std::size_t>(cells_per_side_) * cells_per_side_;
  if (cells_per_side_ == 0 || cells_.size() != cells || cell_stamp_.size() != cells ||
      first_entry_.size() != clusters || !(cell_size_ > 0.0) || entries_.size() >= kNull)
    throw ArchiveError("broad phase: inconsistent grid");
  // Every entry on exactly one list (the free list, a cluster's cells or a cell's overflow),
  // each list ending: a loop would hang insert() or a query. And the clusters' cells and the
  // cells' clusters must be the same pairs.
  std::vector<std::uint8_t> used(entries_.size(), 0);
  const auto take = [&](std::uint32_t e) {
    if (e >= entries_.size() || used[e]) throw ArchiveError("broad phase: bad entry list");
    used[e] = 1;
  };
  std::size_t free_seen = 0;
  for (std::uint32_t e = free_head_; e != kNull; e = entries_[e].next) {
    take(e);
    ++free_seen;
  }
  if (free_seen != free_count_) throw ArchiveError("broad phase: bad free list");
  std::vector<std::pair<std::uint32_t, std::uint32_t>> of_clusters, of_cells;  // (cell, cluster)
  for (std::uint32_t c = 0; c < clusters; ++c) {
    for (std::uint32_t e = first_entry_[c]; e != kNull; e = entries_[e].next) {
      take(e);
      const Entry& entry = entries_[e];
      // Filled from the front; only the first entry of the list may be partly filled.
      const bool full = entry.value[kValuesPerEntry - 1] != kNull;
      if (entry.value[0] == kNull || (entry.value[1] == kNull && entry.value[2] != kNull) ||
          (!full && e != first_entry_[c])) {
        throw ArchiveError("broad phase: bad cell list of a cluster");
      }
      for (const std::uint32_t cell : entry.value) {
        if (cell == kNull) continue;
        if (cell >= cells) throw ArchiveError("broad phase: bad cell of a cluster");
        of_clusters.emplace_back(cell, c);
      }
    }
  }
  for (std::uint32_t k = 0; k < cells; ++k) {
    const Cell& cell = cells_[k];
    if ((cell.count <= kSlots) != (cell.overflow == kNull)) throw ArchiveError("broad phase: bad cell");
    for (std::uint32_t s = 0; s < std::min(cell.count, kSlots); ++s) of_cells.emplace_back(k, cell.slot[s]);
    if (cell.overflow == kNull) continue;
    std::uint32_t listed = kSlots, values = values_in_first_overflow(cell);
    for (std::uint32_t e = cell.overflow; e != kNull; e = entries_[e].next, values = kValuesPerEntry) {
      take(e);
      for (std::uint32_t v = 0; v < values; ++v) of_cells.emplace_back(k, entries_[e].value[v]);
      listed += values;
    }
    if (listed != cell.count) throw ArchiveError("broad phase: bad cell count");
  }
  if (std::find(used.begin(), used.end(), 0) != used.end()) throw ArchiveError("broad phase: an entry on no list");
  std::sort(of_clusters.begin(), of_clusters.end());
  std::sort(of_cells.begin(), of_cells.end());
  if (of_clusters != of_cells || of_clusters.size() != pairs_ ||
      std::adjacent_find(of_cells.begin(), of_cells.end()) != of_cells.end()) {
    throw ArchiveError("broad phase: cells and clusters disagree");
  }
}

}  // namespace fractal
