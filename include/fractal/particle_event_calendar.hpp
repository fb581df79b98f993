// One pending event per particle in a calendar queue (bucketed by time, as in Paul's O(1)
// event list for event-driven MD and Smallenburg's EDMD): the elastic phase's event list.
//
// An event goes into the bucket of floor(time / width). Buckets ahead of the current one
// are chained chunks in a ring; the current bucket is a small binary heap; events beyond
// the ring (and never-events) wait in a far heap and move into the ring as it advances.
// Replacing a particle's event bumps its generation, which makes the old entry stale; stale
// entries are dropped when they surface (and the far heap's, when it grows past n / 2). Only the current bucket is ever ordered, so a new
// event costs an append (no sift through DRAM-resident levels as in a heap of 10^6), and the
// top is always the earliest live event under ParticleEvent::before: the order of a run
// does not depend on the width or the ring size, which assign() derives from the events.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include "fractal/particle_event.hpp"

namespace fractal {

class ParticleEventCalendar {
 public:
  using Entry = ParticleEvent;
  static constexpr std::uint32_t kNoPartner = ParticleEvent::kNoPartner;

  // Starts over from one event per particle: event_of(p) for p < n, whose owner must be p
  // (called twice per particle, so it should be cheap).
  template <class EventOf>
  void assign(std::size_t n, EventOf&& event_of) {
    double earliest = std::numeric_limits<double>::infinity(), sum = 0.0;
    std::size_t finite = 0;
    for (std::uint32_t p = 0; p < n; ++p) {
      const Entry e = event_of(p);
      if (e.owner != p) throw std::logic_error("ParticleEventCalendar::assign: event p must belong to particle p");
      if (std::isfinite(e.time)) {
        earliest = std::min(earliest, e.time);
        sum += e.time;
        ++finite;
      }
    }
    start_over(n, earliest, finite, finite > 0 ? sum / static_cast<double>(finite) - earliest : 0.0);
    for (std::uint32_t p = 0; p < n; ++p) place({event_of(p), 0, 0});
    settle();
  }
  void assign(const std::vector<Entry>& entries) {
    assign(entries.size(), [&](std::uint32_t p) { return entries[p]; });
  }

  // The earliest event (time kNever-like infinity with owner kNoPartner when none is finite).
  const Entry& top() const { return now_.empty() ? sentinel_ : now_.front().event; }
  // The most likely next top after this one, for prefetching (nullptr when none is known).
  const Entry* runner_up() const {
    const Queued* q = runner_up_entry();
    return q == nullptr ? nullptr : &q->event;
  }
  // The hints given with the top and the runner-up (0 when none is known).
  std::uint32_t top_hint() const { return now_.empty() ? 0 : now_.front().hint; }
  std::uint32_t runner_up_hint() const {
    const Queued* q = runner_up_entry();
    return q == nullptr ? 0 : q->hint;
  }

  // Replaces the event of e.owner (its old entry, wherever it is, becomes stale). The hint
  // is kept with the event and never read by the calendar: the caller's note of where the
  // event's data lie (the gas: the owner's cell), to prefetch while it waits its turn.
  void update(const Entry& e, std::uint32_t hint = 0) {
    const std::uint32_t g = ++generation_[e.owner];
    place({e, g, hint});
    if (far_.size() > far_limit_) drop_stale_far();
    settle();
  }

  // Each particle's live event, in particle order (O(size), for checks).
  std::vector<Entry> events() const;
  // Entries (live or stale) in the far heap, for checks.
  std::size_t far_entries() const { return far_.size(); }
  void validate() const;

 private:
  struct Queued {
    Entry event;
    std::uint32_t generation;
    std::uint32_t hint;  // in what would be padding
  };
  static_assert(sizeof(Queued) == 24);
  const Queued* runner_up_entry() const {
    if (now_.size() < 2) return nullptr;
    if (now_.size() == 2 || later(now_[2], now_[1])) return &now_[1];
    return &now_[2];
  }
  // Ring buckets are lists of chunks of this many entries (two 64-byte lines a chunk).
  static constexpr std::uint32_t kChunkEntries = 5;
  struct alignas(64) Chunk {
    Queued entries[kChunkEntries];
    std::uint32_t next;  // the bucket's next older chunk (full), or the free list's
  };
  static constexpr std::uint32_t kNoChunk = UINT32_MAX;
  // A ring bucket: its newest chunk and how full that chunk is, kept here so that an append
  // reads only the ring (small enough for the cache) and merely stores into the chunk.
  struct Bucket {
    std::uint32_t head = kNoChunk;
    std::uint32_t fill = 0;
  };

  // The comparator of the binary heaps: a max-heap under "later" is a min-heap of events.
  // A function object, not a function: passed as a pointer, the heap algorithms called it
  // instead of inlining it.
  struct Later {
    bool operator()(const Queued& a, const Queued& b) const { return b.event.before(a.event); }
  };
  static constexpr Later later{};
  bool live(const Queued& q) const { return generation_[q.event.owner] == q.generation; }

  // The bucket of a time as a double (exact for the integers that fit the ring).
  double bucket_of(double time) const { return std::floor(time / width_); }

  void place(const Queued& q) {
    const double b = bucket_of(q.event.time);
    if (b <= static_cast<double>(current_)) {
      now_.push_back(q);
      std::push_heap(now_.begin(), now_.end(), later);
    } else if (b < static_cast<double>(current_) + static_cast<double>(ring_.size())) {
      append(static_cast<std::uint64_t>(b), q);
    } else {
      far_.push_back(q);
      std::push_heap(far_.begin(), far_.end(), later);
    }
  }

  void append(std::uint64_t bucket, const Queued& q) {
    Bucket& b = ring_[bucket & mask_];
    if (b.head == kNoChunk || b.fill == kChunkEntries) {
      std::uint32_t c = free_;
      if (c != kNoChunk) {
        free_ = chunk(c).next;
      } else {
        c = new_chunk();
      }
      chunk(c).next = b.head;
      b.head = c;
      b.fill = 0;
    }
    chunk(b.head).entries[b.fill++] = q;
    ++ring_entries_;
  }

  // Drops stale tops; when the current bucket runs dry, moves on to the next one that has
  // entries (taking in the far events that the ring now reaches).
  void settle() {
    for (;;) {
      while (!now_.empty() && !live(now_.front())) {
        std::pop_heap(now_.begin(), now_.end(), later);
        now_.pop_back();
      }
      if (!now_.empty()) {
        if (now_.size() > 1) __builtin_prefetch(&generation_[runner_up()->owner]);
        return;
      }
      if (!advance()) return;
    }
  }

  // Calls f(slot, entry) for every entry (live or stale) in the ring.
  template <class F>
  void for_each_in_ring(F&& f) const {
    for (std::uint64_t slot = 0; slot < ring_.size(); ++slot) {
      std::uint32_t count = ring_[slot].fill;
      for (std::uint32_t c = ring_[slot].head; c != kNoChunk; c = chunk(c).next, count = kChunkEntries) {
        for (std::uint32_t k = 0; k < count; ++k) f(slot, chunk(c).entries[k]);
      }
    }
  }

  // Empties the calendar for n particles and sizes the buckets from the events to come: the
  // earliest time, how many are finite and their mean time after the earliest.
  void start_over(std::size_t n, double earliest, std::size_t finite, double horizon);
  bool advance();
  void drain(std::uint64_t bucket);
  void drop_stale_far();
  void take_far();

  double width_ = 1.0;
  std::uint64_t current_ = 0;          // the bucket now_ holds
  std::uint64_t mask_ = 0;             // ring_.size() - 1 (a power of two)
  std::uint64_t ring_entries_ = 0;     // entries (live or stale) in the ring
  std::vector<Bucket> ring_;           // the buckets ahead
  // Chunks live in blocks that never move: growing the pool copies nothing (a vector of
  // chunks would hold its old and new copy at once when it doubles).
  static constexpr std::uint32_t kBlockShift = 12;
  Chunk& chunk(std::uint32_t c) { return blocks_[c >> kBlockShift][c & ((1u << kBlockShift) - 1)]; }
  const Chunk& chunk(std::uint32_t c) const { return blocks_[c >> kBlockShift][c & ((1u << kBlockShift) - 1)]; }
  std::uint32_t new_chunk() {
    if ((chunk_count_ >> kBlockShift) == blocks_.size()) blocks_.push_back(std::make_unique<Chunk[]>(1u << kBlockShift));
    return chunk_count_++;
  }
  std::vector<std::unique_ptr<Chunk[]>> blocks_;
  std::uint32_t chunk_count_ = 0;      // chunks handed out so far (the free list reuses them)
  std::uint32_t free_ = kNoChunk;      // reusable chunks, most recently drained first
  std::vector<Queued> now_;            // heap of the current bucket
  std::vector<Queued> far_;            // heap of events beyond the ring
  // far_ drops its stale entries when it grows past this: a replaced far event stays until
  // the ring reaches its time, and in a dense gas (N = 10^6, nu = 0.78) far_ grew by 0.07
  // entries an event, 34 MB by the end. The limit doubles when most of far_ is live, so
  // the purges cost O(1) an update.
  std::size_t far_limit_ = 0;
  std::vector<std::uint32_t> generation_;
  Entry sentinel_{std::numeric_limits<double>::infinity(), kNoPartner, kNoPartner};
};

}  // namespace fractal
