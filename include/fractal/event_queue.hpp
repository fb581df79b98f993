// The future event list: a 4-ary heap under the total order (time, kind, lower cluster,
// higher cluster, particles), so that simultaneous events pop in a reproducible order.
// Each event carries the versions of its clusters; a popped event whose versions are stale
// is dropped (lazy invalidation), and drop_stale() removes stale ones early.
#pragma once

#include <algorithm>
#include <cstdint>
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

// A 4-ary implicit heap: half the levels of a binary heap, and the four children of a node
// share two cache lines, which matters once the queue outgrows the caches (N ~ 10^6).
class EventQueue {
 public:
  bool empty() const { return heap_.empty(); }
  std::size_t size() const { return heap_.size(); }
  void clear() { heap_.clear(); }
  void reserve(std::size_t n) { heap_.reserve(n); }
  const Event& top() const { return heap_.front(); }

  void push(const Event& e) {
    std::size_t i = heap_.size();
    heap_.push_back(e);
    while (i > 0) {
      const std::size_t parent = (i - 1) / kArity;
      if (!precedes(e, heap_[parent])) break;
      heap_[i] = heap_[parent];
      i = parent;
    }
    heap_[i] = e;
  }

  // Lets f change the event stored at heap()[index] in fields that precedes() does not
  // read (the heap stays a heap).
  template <class F>
  void modify_unordered(std::size_t index, F&& f) {
    f(heap_[index]);
  }

  // The heap as stored; restore() takes back exactly what heap() gave.
  const std::vector<Event>& heap() const { return heap_; }
  void restore(std::vector<Event> heap) { heap_ = std::move(heap); }

  Event pop() {
    const Event top = heap_.front();
    const Event last = heap_.back();
    heap_.pop_back();
    if (!heap_.empty()) sift_down(0, last);
    return top;
  }

  // Drops every event for which stale(event) holds, in place, and gives the pages beyond
  // the remaining events back to the system (a vector keeps every page it ever touched; a
  // copy into a smaller array would hold both at once). Returns how many were dropped. Later
  // pops follow precedes() as before; only events equal under it (copies of one contact
  // with other versions, of which at most one is live) may come out in another order.
  template <class Stale>
  std::size_t drop_stale(Stale&& stale) {
    const std::size_t dropped = std::erase_if(heap_, stale);
    // Floyd's heap construction: sift every parent down, the last first.
    for (std::size_t i = heap_.size() / kArity + 1; i-- > 0;) {
      if (i < heap_.size()) sift_down(i, heap_[i]);
    }
    release_pages_after(heap_.data() + heap_.size(), heap_.data() + heap_.capacity());
    return dropped;
  }

 private:
  static constexpr std::size_t kArity = 4;

  // Puts e at hole i or below it, moving earlier children up.
  void sift_down(std::size_t i, const Event e) {
    const std::size_t n = heap_.size();
    while (true) {
      const std::size_t first = kArity * i + 1;
      if (first >= n) break;
      std::size_t best = first;
      const std::size_t end = std::min(first + kArity, n);
      for (std::size_t c = first + 1; c < end; ++c) {
        if (precedes(heap_[c], heap_[best])) best = c;
      }
      if (!precedes(heap_[best], e)) break;
      heap_[i] = heap_[best];
      i = best;
    }
    heap_[i] = e;
  }
  std::vector<Event> heap_;
};

}  // namespace fractal
