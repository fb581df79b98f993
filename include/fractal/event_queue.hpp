// The future event list: a binary heap under the total order (time, kind, lower cluster,
// higher cluster, particles), so that simultaneous events pop in a reproducible order.
// Events are never removed early: each carries the versions of its clusters and a popped
// event whose versions are stale is dropped (lazy invalidation).
#pragma once

#include <algorithm>
#include <cstdint>
#include <vector>

namespace fractal {

// Contacts before refreshes at the same time: a refresh never hides a contact at its instant.
enum class EventKind : std::uint8_t { contact = 0, refresh = 1 };

struct Event {  // 32 bytes
  double time;
  std::uint32_t cluster_a;  // the lower id for contacts; the refreshed cluster for refreshes
  std::uint32_t cluster_b;
  std::uint32_t particle_a;
  std::uint32_t particle_b;
  std::uint32_t version_a;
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

class EventQueue {
 public:
  bool empty() const { return heap_.empty(); }
  std::size_t size() const { return heap_.size(); }
  void clear() { heap_.clear(); }
  void reserve(std::size_t n) { heap_.reserve(n); }
  void push(const Event& e) {
    heap_.push_back(e);
    std::push_heap(heap_.begin(), heap_.end(), later);
  }
  const Event& top() const { return heap_.front(); }
  Event pop() {
    std::pop_heap(heap_.begin(), heap_.end(), later);
    const Event e = heap_.back();
    heap_.pop_back();
    return e;
  }

 private:
  static bool later(const Event& x, const Event& y) { return precedes(y, x); }
  std::vector<Event> heap_;
};

}  // namespace fractal
