// One event per particle in an indexed 4-ary min-heap (Smallenburg's EDMD scheme): the
// elastic phase updates a particle's event in place instead of pushing new ones, so the
// heap never holds more than N entries and needs no stale-event garbage.
// Invariant: entry k is no later than its children 4k+1..4k+4 under Entry::before, and
// slot_[entries_[k].owner] == k. The four children of an entry fill one 64-byte cache line
// (the array starts three entries before a line boundary), and a sift-down prefetches the
// grandchildren while it compares the children: at N = 10^6 the lower levels live in DRAM.
#pragma once

#include <cstddef>
#include <cstdint>
#include <new>
#include <stdexcept>
#include <vector>

namespace fractal {

class ParticleEventHeap {
 public:
  static constexpr std::uint32_t kNoPartner = UINT32_MAX;

  // 16 bytes: the heap is the hottest structure of the elastic phase.
  struct Entry {
    double time;
    std::uint32_t owner;    // the particle whose next event this is
    std::uint32_t partner;  // the other particle of a collision, kNoPartner for a cell crossing

    // A total order: time, then the pair (lower id, higher id; a crossing's partner sorts
    // last), then the owner, so that equal times never depend on heap layout.
    bool before(const Entry& o) const {
      if (time != o.time) return time < o.time;
      const std::uint32_t lo = owner < partner ? owner : partner, hi = owner < partner ? partner : owner;
      const std::uint32_t olo = o.owner < o.partner ? o.owner : o.partner;
      const std::uint32_t ohi = o.owner < o.partner ? o.partner : o.owner;
      if (lo != olo) return lo < olo;
      if (hi != ohi) return hi < ohi;
      return owner < o.owner;
    }
  };

  // Builds the heap from one entry per particle, entries[p].owner == p.
  void assign(const std::vector<Entry>& entries) {
    size_ = entries.size();
    storage_.assign(size_ + kPad, Entry{0.0, 0, 0});
    slot_.resize(size_);
    for (std::uint32_t k = 0; k < size_; ++k) {
      if (entries[k].owner != k) throw std::logic_error("ParticleEventHeap::assign: entry k must belong to particle k");
      at(k) = entries[k];
      slot_[k] = k;
    }
    if (size_ > 1) {
      for (std::size_t k = (size_ - 2) / 4 + 1; k-- > 0;) sift_down(k);
    }
  }

  const Entry& top() const { return at(0); }
  // The earliest of the top's children: the next top unless the top's own replacement comes
  // earlier (none with fewer than two entries). For prefetching the next event's data.
  const Entry* runner_up() const {
    if (size_ < 2) return nullptr;
    const std::size_t last = size_ < 5 ? size_ : 5;
    std::size_t best = 1;
    for (std::size_t c = 2; c < last; ++c) {
      if (at(c).before(at(best))) best = c;
    }
    return &at(best);
  }
  std::size_t size() const { return size_; }
  const Entry& of(std::uint32_t particle) const { return at(slot_[particle]); }

  // Replaces the event of e.owner.
  void update(const Entry& e) {
    const std::size_t k = slot_[e.owner];
    const bool earlier = e.before(at(k));
    at(k) = e;
    if (earlier) {
      sift_up(k);
    } else {
      sift_down(k);
    }
  }

  void validate() const {
    if (reinterpret_cast<std::uintptr_t>(&storage_[kPad + 1]) % 64 != 0) throw std::logic_error("ParticleEventHeap: children not line-aligned");
    for (std::size_t k = 0; k < size_; ++k) {
      if (slot_[at(k).owner] != k) throw std::logic_error("ParticleEventHeap: slot index broken");
      if (k > 0 && at(k).before(at((k - 1) / 4))) throw std::logic_error("ParticleEventHeap: heap order broken");
    }
  }

 private:
  // Entry k lives at storage_[k + kPad]: children 4k+1.. then start at byte 64(k+1).
  static constexpr std::size_t kPad = 3;

  template <class T>
  struct LineAligned {
    using value_type = T;
    LineAligned() = default;
    template <class U>
    LineAligned(const LineAligned<U>&) {}
    T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t{64})); }
    void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t{64}); }
    bool operator==(const LineAligned&) const { return true; }
  };

  Entry& at(std::size_t k) { return storage_[k + kPad]; }
  const Entry& at(std::size_t k) const { return storage_[k + kPad]; }

  void place(std::size_t k, const Entry& e) {
    at(k) = e;
    slot_[e.owner] = static_cast<std::uint32_t>(k);
  }

  void sift_up(std::size_t k) {
    const Entry e = at(k);
    while (k > 0) {
      const std::size_t parent = (k - 1) / 4;
      if (!e.before(at(parent))) break;
      place(k, at(parent));
      k = parent;
    }
    place(k, e);
  }

  void sift_down(std::size_t k) {
    const Entry e = at(k);
    const std::size_t n = size_;
    for (;;) {
      const std::size_t first = 4 * k + 1;
      if (first >= n) break;
      // The four possible next groups, one line each, load while this group is compared.
      for (std::size_t g = 0; g < 4 && 4 * (first + g) + 1 < n; ++g) __builtin_prefetch(&storage_[kPad + 4 * (first + g) + 1]);
      std::size_t best = first;
      const std::size_t last = first + 4 < n ? first + 4 : n;
      for (std::size_t c = first + 1; c < last; ++c) {
        if (at(c).before(at(best))) best = c;
      }
      if (!at(best).before(e)) break;
      place(k, at(best));
      k = best;
    }
    place(k, e);
  }

  std::vector<Entry, LineAligned<Entry>> storage_;
  std::size_t size_ = 0;
  std::vector<std::uint32_t> slot_;
};

}  // namespace fractal
