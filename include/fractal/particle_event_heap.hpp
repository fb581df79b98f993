// One event per particle in an indexed 4-ary min-heap (Smallenburg's EDMD scheme): the
// elastic phase updates a particle's event in place instead of pushing new ones, so the
// heap never holds more than N entries and needs no stale-event garbage.
// Invariant: entry k is no later than its children 4k+1..4k+4 under Entry::before, and
// slot_[entries_[k].owner] == k.
#pragma once

#include <cstdint>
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
  void assign(std::vector<Entry> entries) {
    entries_ = std::move(entries);
    slot_.resize(entries_.size());
    for (std::uint32_t k = 0; k < entries_.size(); ++k) {
      if (entries_[k].owner != k) throw std::logic_error("ParticleEventHeap::assign: entry k must belong to particle k");
      slot_[k] = k;
    }
    if (entries_.size() > 1) {
      for (std::size_t k = (entries_.size() - 2) / 4 + 1; k-- > 0;) sift_down(k);
    }
  }

  const Entry& top() const { return entries_.front(); }
  std::size_t size() const { return entries_.size(); }
  const Entry& of(std::uint32_t particle) const { return entries_[slot_[particle]]; }

  // Replaces the event of e.owner.
  void update(const Entry& e) {
    const std::size_t k = slot_[e.owner];
    const bool earlier = e.before(entries_[k]);
    entries_[k] = e;
    if (earlier) {
      sift_up(k);
    } else {
      sift_down(k);
    }
  }

  void validate() const {
    for (std::size_t k = 0; k < entries_.size(); ++k) {
      if (slot_[entries_[k].owner] != k) throw std::logic_error("ParticleEventHeap: slot index broken");
      if (k > 0 && entries_[k].before(entries_[(k - 1) / 4])) throw std::logic_error("ParticleEventHeap: heap order broken");
    }
  }

 private:
  void place(std::size_t k, const Entry& e) {
    entries_[k] = e;
    slot_[e.owner] = static_cast<std::uint32_t>(k);
  }

  void sift_up(std::size_t k) {
    const Entry e = entries_[k];
    while (k > 0) {
      const std::size_t parent = (k - 1) / 4;
      if (!e.before(entries_[parent])) break;
      place(k, entries_[parent]);
      k = parent;
    }
    place(k, e);
  }

  void sift_down(std::size_t k) {
    const Entry e = entries_[k];
    const std::size_t n = entries_.size();
    for (;;) {
      const std::size_t first = 4 * k + 1;
      if (first >= n) break;
      std::size_t best = first;
      const std::size_t last = first + 4 < n ? first + 4 : n;
      for (std::size_t c = first + 1; c < last; ++c) {
        if (entries_[c].before(entries_[best])) best = c;
      }
      if (!entries_[best].before(e)) break;
      place(k, entries_[best]);
      k = best;
    }
    place(k, e);
  }

  std::vector<Entry> entries_;
  std::vector<std::uint32_t> slot_;
};

}  // namespace fractal
