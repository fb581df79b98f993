// One pending event per particle in a calendar queue (bucketed by time, as in Paul's O(1)
// event list for event-driven MD and Smallenburg's EDMD): the elastic phase's event list.
//
// An event goes into the bucket of floor(time / width). The current bucket is a small binary
// heap; the rest of the current group of buckets (up to 2^k of them) are chained chunks; the
// groups ahead, in a ring, are chained chunks of their own (a two-level calendar, like a
// ladder queue's rungs), which go to their buckets when their group comes up; events beyond
// the ring (and never events that name a partner) wait in a far heap and move in as the ring advances. Replacing
// a particle's event bumps its generation, which makes the old entry stale; stale entries
// are dropped when they surface (and the far heap's, when it grows past an eighth of the
// particles that had events at assign()). A never event without a partner (infinite time, kNoPartner)
// is not stored at all: it can never come due, and a calendar for a subset of the particles
// (a strip of the gas) gives every other particle that event. Only the
// current bucket is ever ordered, so a new event costs an append to one of about a thousand
// lists whose ends stay in the cache (no sift through DRAM-resident levels as in a heap of
// 10^6), and the top is always the earliest live event under ParticleEvent::before: the
// order of a run does not depend on the width, the groups or the ring size, which assign()
// derives from the events.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <stdexcept>
#include <vector>

#include "fractal/floor.hpp"
#include "fractal/particle_event.hpp"

namespace fractal {

// Aligned to a cache line: the strips' calendars lie side by side in a vector, each written by
// its own thread at every event, and must not share a line.
class alignas(64) ParticleEventCalendar {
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
    for (std::uint32_t p = 0; p < n; ++p) place(event_of(p), 0, 0);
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
  // A guess at the event after the runner-up, for prefetching two events ahead: the
  // current bucket's other entry beside the runner-up next to the top (nullptr when there
  // is none; it may be stale, or not the third in order). `hint` is set to its hint.
  const Entry* after_runner_up(std::uint32_t& hint) const {
    if (now_.size() < 3) return nullptr;
    const Queued& q = runner_up_entry() == &now_[1] ? now_[2] : now_[1];
    hint = q.hint;
    return &q.event;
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
  // (By value, as place() takes its parts: a 16-byte event travels in two registers, while
  // one read through a reference from the caller's separate stores of its parts could not be
  // forwarded from them and waited for every older store to reach the cache.)
  void update(const Entry e, std::uint32_t hint = 0) {
    const std::uint32_t g = ++generation_[e.owner];
    place(e, g, hint);
    if (far_.size() > far_limit_) drop_stale_far();
    settle();
  }

  // What update() of particle p's event reads first (its generation), fetched ahead.
  void prefetch_update(std::uint32_t p) const { __builtin_prefetch(&generation_[p]); }
  // Each particle's live event, in particle order (O(size), for checks); a particle without
  // a stored entry has the never event {infinity, p, kNoPartner}.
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
  // A list of entries in chunks of Entries, newest chunk first (the older ones are full).
  template <std::uint32_t Entries>
  struct alignas(64) ChunkOf {
    Queued entries[Entries];
    std::uint32_t next;  // the list's next older chunk, or the free list's
  };
  static constexpr std::uint32_t kNoChunk = UINT32_MAX;
  // A list's newest chunk and how full that chunk is, kept apart from the chunks so that an
  // append reads only its list head and merely stores into the chunk.
  struct Bucket {
    std::uint32_t head = kNoChunk;
    std::uint32_t fill = 0;
  };
  // Chunks live in blocks that never move: growing a pool copies nothing (a vector of
  // chunks would hold its old and new copy at once when it doubles).
  template <std::uint32_t Entries>
  class Pool {
   public:
    using Chunk = ChunkOf<Entries>;
    Chunk& operator[](std::uint32_t c) { return blocks_[c >> kBlockShift][c & kBlockMask]; }
    const Chunk& operator[](std::uint32_t c) const { return blocks_[c >> kBlockShift][c & kBlockMask]; }
    // Appends q to the list b (a new chunk from the free list or the pool when it is full).
    void append(Bucket& b, const Queued& q) {
      if (b.head == kNoChunk || b.fill == Entries) {
        std::uint32_t c = free_;
        if (c != kNoChunk) {
          free_ = (*this)[c].next;
        } else {
          if ((count_ >> kBlockShift) == blocks_.size()) blocks_.push_back(std::make_unique<Chunk[]>(kBlockMask + 1));
          c = count_++;
        }
        (*this)[c].next = b.head;
        b.head = c;
        b.fill = 0;
      }
      (*this)[b.head].entries[b.fill++] = q;
    }
    // Calls f(entry) for every entry of list b, then empties it (its chunks to the free list).
    // ahead(entry) is called for a whole chunk's entries before f is called for any of them
    // (to prefetch what f reads).
    template <class F, class Ahead>
    void drain(Bucket& b, F&& f, Ahead&& ahead) {
      std::uint32_t c = b.head, count = b.fill;
      b = Bucket{};
      while (c != kNoChunk) {
        Chunk& drained = (*this)[c];
        const std::uint32_t next = drained.next;
        if (next != kNoChunk) __builtin_prefetch(&(*this)[next]);
        for (std::uint32_t k = 0; k < count; ++k) ahead(drained.entries[k]);
        for (std::uint32_t k = 0; k < count; ++k) f(drained.entries[k]);
        drained.next = free_;
        free_ = c;
        c = next;
        count = Entries;
      }
    }
    template <class F>
    void for_each(const Bucket& b, F&& f) const {
      std::uint32_t count = b.fill;
      for (std::uint32_t c = b.head; c != kNoChunk; c = (*this)[c].next, count = Entries) {
        for (std::uint32_t k = 0; k < count; ++k) f((*this)[c].entries[k]);
      }
    }
    void reset() {  // every chunk free again; the blocks stay allocated for reuse
      count_ = 0;
      free_ = kNoChunk;
    }

   private:
    // A block: 256 chunks of 64 entries (400 KB) or 4096 of 5 (512 KB).
    static constexpr std::uint32_t kBlockShift = Entries > 8 ? 8 : 12;
    static constexpr std::uint32_t kBlockMask = (1u << kBlockShift) - 1;
    std::vector<std::unique_ptr<Chunk[]>> blocks_;
    std::uint32_t count_ = 0;       // chunks handed out so far (the free list reuses them)
    std::uint32_t free_ = kNoChunk;  // reusable chunks, most recently drained first
  };
  // Buckets of the current group after the current bucket: chunks of 5 entries (two lines).
  // A group ahead: chunks of 64 entries, so that the thousand groups' newest chunks stay
  // in the cache while events are appended to them at random (appends straight into buckets
  // spread over a ring of 2 MB and their chunks over 25 MB missed twice an event at N = 10^6).
  static constexpr std::uint32_t kFineEntries = 5;
  static constexpr std::uint32_t kGroupEntries = 64;

  // The comparator of the binary heaps: a max-heap under "later" is a min-heap of events.
  // A function object, not a function: passed as a pointer, the heap algorithms called it
  // instead of inlining it.
  struct Later {
    bool operator()(const Queued& a, const Queued& b) const { return b.event.before(a.event); }
  };
  static constexpr Later later{};
  bool live(const Queued& q) const { return generation_[q.event.owner] == q.generation; }
  // What live(q) reads, fetched: a drained list's generations are fetched a chunk at a time
  // before any is tested (read one after another, each a miss in an array of 4 MB at
  // N = 10^6: N = 10^6 one-strip segments -2 % an event at nu = 0.3, -2.5 % dilute).
  void fetch_generation(const Queued& q) const { __builtin_prefetch(&generation_[q.event.owner]); }

  // The bucket of a time as a double (exact for the integers that fit the ring). By the
  // width's reciprocal: a product is monotone in the time as the quotient is, so buckets
  // still hold their events in time order, and it does not wait for a division at every
  // update (whichever bucket an event falls in, the order of the run is the same).
  double bucket_of(double time) const { return floor_of(time * per_width_); }
  // The first bucket beyond the current group, and beyond the reach of the groups ahead.
  double group_end() const { return static_cast<double>((group_ + 1) << group_shift_); }
  double reach() const { return static_cast<double>((group_ + groups_.size()) << group_shift_); }

  static bool never(const Entry& e) {
    return e.partner == kNoPartner && e.time == std::numeric_limits<double>::infinity();
  }
  void place(const Entry e, std::uint32_t generation, std::uint32_t hint) {
    const Queued q{e, generation, hint};
    if (never(q.event)) return;  // implicit: the particle has no stored entry
    const double b = bucket_of(q.event.time);
    if (b <= static_cast<double>(current_)) {
      now_.push_back(q);
      std::push_heap(now_.begin(), now_.end(), later);
    } else if (b < group_end()) {
      fine_pool_.append(fine_[static_cast<std::uint64_t>(b) & fine_mask_], q);
      ++ring_entries_;
    } else if (b < reach()) {
      group_pool_.append(groups_[(static_cast<std::uint64_t>(b) >> group_shift_) & group_mask_], q);
      ++ring_entries_;
    } else {
      far_.push_back(q);
      std::push_heap(far_.begin(), far_.end(), later);
    }
  }

  // now_ is a binary heap under `later`, kept as std::pop_heap and std::make_heap would keep
  // it but with each step's child picked without a branch (std's choice mispredicted about
  // every other level).
  // Removes the top (as pop_heap and pop_back).
  void pop_now() {
    const std::size_t n = now_.size() - 1;
    sift(0, now_[n], n);  // the last entry, still there, into the hole at the top
    now_.pop_back();
  }
  // All of now_ made a heap.
  void make_now() {
    for (std::size_t i = now_.size() / 2; i-- > 0;) sift(i, now_[i], now_.size());
  }
  // Fills the hole at h[hole] of h[0, n), whose subtrees below it are heaps, with q (Floyd's:
  // the hole goes down to a leaf along the earlier child, then q comes back up, no higher
  // than where the hole was).
  void sift(std::size_t hole, const Queued q, std::size_t n) {
    Queued* const h = now_.data();
    const std::size_t top = hole;
    for (std::size_t c = 2 * hole + 1; c < n; c = 2 * hole + 1) {
      const std::size_t right = c + 1 < n ? c + 1 : c;
      c += static_cast<std::size_t>(later(h[c], h[right]));
      h[hole] = h[c];
      hole = c;
    }
    while (hole > top) {
      const std::size_t parent = (hole - 1) / 2;
      if (!later(h[parent], q)) break;
      h[hole] = h[parent];
      hole = parent;
    }
    h[hole] = q;
  }

  // Drops stale tops; when the current heap is down to its top (or empty), moves on to the
  // next bucket that has entries (taking in the far events that the ring now reaches), whose
  // entries join the heap: all are later than the top, which stays first.
  void settle() {
    for (;;) {
      while (!now_.empty() && !live(now_.front())) pop_now();
      if (now_.size() > 1) {
        __builtin_prefetch(&generation_[runner_up()->owner]);
        return;
      }
      // A top alone: the next bucket joins it now, so that the event after the top is known
      // (and its data fetched) while the top runs (N = 10^6, nu = 0.3: 6 % of events had no
      // runner-up; -2 % an event).
      if (!advance()) return;
    }
  }

  // Calls f(entry) for every entry (live or stale) in the buckets of the current group and
  // in the groups ahead.
  template <class F>
  void for_each_in_ring(F&& f) const {
    for (const Bucket& b : fine_) fine_pool_.for_each(b, f);
    for (const Bucket& g : groups_) group_pool_.for_each(g, f);
  }

  // Empties the calendar for n particles and sizes the buckets from the events to come: the
  // earliest time, how many are finite and their mean time after the earliest.
  void start_over(std::size_t n, double earliest, std::size_t finite, double horizon);
  bool advance();
  void enter_group(std::uint64_t group);
  void drain(std::uint64_t bucket);
  void drop_stale_far();
  void take_far();

  double width_ = 1.0;
  double per_width_ = 1.0;             // 1 / width_
  std::uint64_t current_ = 0;          // the bucket now_ holds
  std::uint64_t group_ = 0;            // the group of the current bucket
  std::uint32_t group_shift_ = 0;      // a group is 2^group_shift_ buckets
  std::uint64_t fine_mask_ = 0;        // fine_.size() - 1
  std::uint64_t group_mask_ = 0;       // groups_.size() - 1 (powers of two)
  std::uint64_t ring_entries_ = 0;     // entries (live or stale) in fine_ and groups_
  std::vector<Bucket> fine_;           // the current group's buckets (those after current_)
  std::vector<Bucket> groups_;         // the groups ahead, in a ring
  Pool<kFineEntries> fine_pool_;
  Pool<kGroupEntries> group_pool_;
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
