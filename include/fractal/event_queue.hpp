// The future event list: a 4-ary heap under the total order (time, kind, lower cluster,
// higher cluster, particles), so that simultaneous events pop in a reproducible order.
// Each event carries the versions of its clusters; a popped event whose versions are stale
// is dropped (lazy invalidation), and drop_stale() removes stale ones early.
#pragma once

#include <algorithm>
#include <cstdint>
#include <limits>
#include <vector>

#include "fractal/release_pages.hpp"

namespace fractal {

// Contacts before refreshes at the same time: a refresh never hides a contact at its instant.
enum class EventKind : std::uint8_t { contact = 0, refresh = 1 };

struct Event {  // 32 bytes
  double time;
  std::uint32_t cluster_a;  // the lower id for contacts; the refreshed cluster for refreshes
  std::uint32_t cluster_b;
  std::uint32_t particle_a;
  std::uint32_t particle_b;
  std::uint32_t version_a : 30;  // the clusters' versions, modulo 2^30 and 2^24
  // The earliest contact that a cluster's prediction pushed carries that cluster's refresh:
  // should the contact come due stale while the cluster is unchanged, the refresh is pushed
  // then (Simulation). Not part of the order.
  std::uint32_t refresh_a : 1;
  std::uint32_t refresh_b : 1;
  std::uint32_t version_b : 24;
  EventKind kind;
};
static_assert(sizeof(Event) == 32);

inline bool precedes(const Event& x, const Event& y) {
  if (x.time != y.time) return x.time < y.time;
  if (x.kind != y.kind) return x.kind < y.kind;
  if (x.cluster_a != y.cluster_a) return x.cluster_a < y.cluster_a;
  if (x.cluster_b != y.cluster_b) return x.cluster_b < y.cluster_b;
  if (x.particle_a != y.particle_a) return x.particle_a < y.particle_a;
  return x.particle_b < y.particle_b;
}

// Two tiers: the events up to a split time in a 4-ary implicit heap (the four children of a
// node share two cache lines), the later ones in an unordered list. When the heap runs dry,
// about a sixteenth of the list (its earliest, by a sampled quantile of the times) moves into
// it in one pass. At N = 10^6 a single heap of all events (2-3 million, 64-96 MB) cost three
// or four DRAM misses a pop down its lower levels, 12 % of a dilute aggregation; the heap
// now holds a few MB, and every event is read about 16 times in streaming passes instead.
// Pops follow precedes(); only events equal under it (copies of one contact with other
// versions, of which at most one is live) may come out in an order that depends on history.
class EventQueue {
 public:
  bool empty() const { return near_.empty(); }  // the heap is empty only when the list is
  std::size_t size() const { return near_.size() + far_.size(); }
  void clear() {
    near_.clear();
    far_.clear();
    split_ = -kInfinity;
  }
  void reserve(std::size_t n) { far_.reserve(n); }
  const Event& top() const { return near_.front(); }

  void push(const Event& e) {
    if (e.time > split_) {
      far_.push_back(e);
      if (near_.empty()) refill();
      return;
    }
    std::size_t i = near_.size();
    near_.push_back(e);
    while (i > 0) {
      const std::size_t parent = (i - 1) / kArity;
      if (!precedes(e, near_[parent])) break;
      near_[i] = near_[parent];
      i = parent;
    }
    near_[i] = e;
  }

  Event pop() {
    const Event top = near_.front();
    const Event last = near_.back();
    near_.pop_back();
    if (!near_.empty()) {
      sift_down(0, last);
    } else if (!far_.empty()) {
      refill();
    }
    return top;
  }

  // The events as stored, index < size() (the heap's, then the list's), in an order that
  // depends on history.
  const Event& stored(std::size_t index) const { return const_cast<EventQueue&>(*this).at(index); }
  // Lets f change the event stored at `index` in fields that precedes() does not read.
  template <class F>
  void modify_unordered(std::size_t index, F&& f) {
    f(at(index));
  }
  // All events (for a saved state); restore() takes them back in any order.
  std::vector<Event> events() const {
    std::vector<Event> all(near_);
    all.insert(all.end(), far_.begin(), far_.end());
    return all;
  }
  void restore(std::vector<Event> events) {
    near_.clear();
    far_ = std::move(events);
    split_ = -kInfinity;
    if (!far_.empty()) refill();
  }

  // Drops every event for which stale(event) holds, in place, and gives the pages beyond
  // the remaining events back to the system (a vector keeps every page it ever touched; a
  // copy into a smaller array would hold both at once). Returns how many were dropped.
  template <class Stale>
  std::size_t drop_stale(Stale&& stale) {
    const std::size_t dropped = std::erase_if(near_, stale) + std::erase_if(far_, stale);
    make_heap();
    if (near_.empty() && !far_.empty()) refill();
    release_pages_after(near_.data() + near_.size(), near_.data() + near_.capacity());
    release_pages_after(far_.data() + far_.size(), far_.data() + far_.capacity());
    return dropped;
  }

 private:
  static constexpr std::size_t kArity = 4;
  static constexpr double kInfinity = std::numeric_limits<double>::infinity();
  // A refill moves about 1/kShare of the list, and at least kMinMove events when it has them;
  // the split is the quantile of up to kSamples times read at even strides.
  static constexpr std::size_t kShare = 16;
  static constexpr std::size_t kMinMove = 256;
  static constexpr std::size_t kSamples = 1024;

  // Puts e at hole i or below it, moving earlier children up.
  void sift_down(std::size_t i, const Event e) {
    const std::size_t n = near_.size();
    while (true) {
      const std::size_t first = kArity * i + 1;
      if (first >= n) break;
      std::size_t best = first;
      const std::size_t end = std::min(first + kArity, n);
      for (std::size_t c = first + 1; c < end; ++c) {
        if (precedes(near_[c], near_[best])) best = c;
      }
      if (!precedes(near_[best], e)) break;
      near_[i] = near_[best];
      i = best;
    }
    near_[i] = e;
  }

  // The heap is empty and the list is not: a new split at a sampled quantile of the list's
  // times, and every event up to it into the heap (at least one: the sample's minimum).
  void refill() {
    const std::size_t n = far_.size();
    if (n == 0) return;
    const std::size_t samples = std::min(n, kSamples);
    double sample[kSamples] = {};
    for (std::size_t k = 0; k < samples; ++k) sample[k] = far_[k * n / samples].time;
    const std::size_t move = std::max(n / kShare, std::min(n, kMinMove));
    const std::size_t rank = std::min(samples - 1, move * samples / n);
    std::nth_element(sample, sample + rank, sample + samples);
    split_ = sample[rank];
    std::size_t kept = 0;
    for (std::size_t k = 0; k < n; ++k) {
      if (far_[k].time <= split_) {
        near_.push_back(far_[k]);
      } else {
        far_[kept++] = far_[k];
      }
    }
    far_.resize(kept);
    make_heap();
  }

  // Floyd's heap construction over near_: sift every parent down, the last first.
  void make_heap() {
    for (std::size_t i = near_.size() / kArity + 1; i-- > 0;) {
      if (i < near_.size()) sift_down(i, near_[i]);
    }
  }
  Event& at(std::size_t index) { return index < near_.size() ? near_[index] : far_[index - near_.size()]; }

  std::vector<Event> near_;  // a heap of every event at or before split_
  std::vector<Event> far_;   // every event after split_, unordered
  double split_ = -kInfinity;
};

}  // namespace fractal
