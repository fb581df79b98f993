// The event queue pops in the total order (time, kind, lower cluster, higher cluster,
// particles), so simultaneous events come out the same way every run.
#include "fractal/event_queue.hpp"

#include <gtest/gtest.h>

#include <queue>
#include <random>
#include <vector>

namespace fractal {
namespace {

Event contact(double t, std::uint32_t a, std::uint32_t b, std::uint32_t pa = 0, std::uint32_t pb = 0) {
  return {t, a, b, pa, pb, 0, 0, 0, 0, EventKind::contact};
}

TEST(EventQueue, PopsInTimeOrder) {
  EventQueue q;
  std::mt19937_64 rng(7);
  for (int i = 0; i < 1000; ++i) q.push(contact(static_cast<double>(rng() % 100000), 1, 2));
  double last = -1.0;
  while (!q.empty()) {
    const Event e = q.pop();
    EXPECT_GE(e.time, last);
    last = e.time;
  }
}

TEST(EventQueue, SimultaneousEventsFollowTheTotalOrder) {
  EventQueue q;
  q.push({1.0, 0, UINT32_MAX, 0, 0, 0, 0, 0, 0, EventKind::refresh});
  q.push(contact(1.0, 3, 9, 5, 6));
  q.push(contact(1.0, 3, 4, 8, 1));
  q.push(contact(1.0, 3, 4, 2, 7));
  q.push(contact(1.0, 2, 8));
  const Event a = q.pop(), b = q.pop(), c = q.pop(), d = q.pop(), e = q.pop();
  EXPECT_EQ(a.cluster_a, 2u);
  EXPECT_EQ(b.particle_a, 2u);
  EXPECT_EQ(c.particle_a, 8u);
  EXPECT_EQ(d.cluster_b, 9u);
  EXPECT_EQ(e.kind, EventKind::refresh);  // contacts before refreshes at the same time
}

// Dropping stale events (here: odd version_a) leaves the others to pop in the same order.
TEST(EventQueue, DropStaleKeepsTheOrderOfTheRest) {
  EventQueue q, kept;
  q.reserve(4096);
  std::mt19937_64 rng(3);
  std::size_t stale = 0;
  for (int i = 0; i < 3000; ++i) {
    Event e = contact(static_cast<double>(rng() % 500), rng() % 7, 7 + rng() % 7, rng() % 5, rng() % 5);
    e.version_a = static_cast<std::uint32_t>(rng() % 2);
    q.push(e);
    if (e.version_a == 1) {
      ++stale;
    } else {
      kept.push(e);
    }
    if (i == 1000) {  // pops before the drop as well
      for (int k = 0; k < 100; ++k) {
        const Event x = q.pop();
        if (x.version_a == 1) {
          --stale;
        } else {
          const Event y = kept.pop();
          ASSERT_EQ(x.time, y.time);
        }
      }
    }
  }
  EXPECT_EQ(q.drop_stale([](const Event& e) { return e.version_a == 1; }), stale);
  ASSERT_EQ(q.size(), kept.size());
  while (!q.empty()) {
    const Event x = q.pop(), y = kept.pop();
    ASSERT_EQ(x.time, y.time);
    ASSERT_EQ(x.cluster_a, y.cluster_a);
    ASSERT_EQ(x.cluster_b, y.cluster_b);
    ASSERT_EQ(x.particle_a, y.particle_a);
    ASSERT_EQ(x.particle_b, y.particle_b);
    ASSERT_EQ(x.version_a, 0u);
  }
}

bool same_key(const Event& x, const Event& y) { return !precedes(x, y) && !precedes(y, x); }

struct Later {
  bool operator()(const Event& x, const Event& y) const { return precedes(y, x); }
};
using Reference = std::priority_queue<Event, std::vector<Event>, Later>;

// A run like the engine's (pops in order, pushes no earlier than the last pop, many exactly
// simultaneous), long enough for many moves from the list into the heap, against a plain
// priority queue; a copy restored from the saved events halfway pops the same from there on.
TEST(EventQueue, LongRunsAndRestoredCopiesPopLikeAPriorityQueue) {
  EventQueue q;
  Reference ref;
  std::mt19937_64 rng(11);
  auto make = [&](double now) {
    // Integer times: ties at the split time and between events are common.
    Event e = contact(now + static_cast<double>(rng() % 2000), rng() % 50, 50 + rng() % 50, rng() % 3, rng() % 3);
    if (rng() % 4 == 0) e = {e.time, e.cluster_a, UINT32_MAX, 0, 0, 0, 0, 0, 0, EventKind::refresh};
    return e;
  };
  for (int i = 0; i < 20000; ++i) {
    const Event e = make(0.0);
    q.push(e);
    ref.push(e);
  }
  EventQueue restored;
  Reference restored_ref;
  for (int step = 0; step < 60000; ++step) {
    if (step == 30000) {
      restored.restore(q.events());
      restored_ref = ref;
      ASSERT_EQ(restored.size(), q.size());
    }
    ASSERT_FALSE(q.empty());
    const Event e = q.pop();
    ASSERT_TRUE(same_key(e, ref.top())) << "step " << step;
    ref.pop();
    if (step >= 30000) {
      const Event r = restored.pop();
      ASSERT_TRUE(same_key(r, restored_ref.top())) << "restored, step " << step;
      restored_ref.pop();
    }
    for (std::uint64_t k = rng() % 3; k > 0; --k) {  // 0, 1 or 2 new events, so the queue breathes
      const Event next = make(e.time);
      q.push(next);
      ref.push(next);
      if (step >= 30000) {
        restored.push(next);
        restored_ref.push(next);
      }
    }
    ASSERT_EQ(q.size(), ref.size());
  }
  while (!q.empty()) {
    ASSERT_TRUE(same_key(q.pop(), ref.top()));
    ref.pop();
  }
  EXPECT_TRUE(ref.empty());
}

// stored(i) for i < size() reaches every event once, wherever it is kept.
TEST(EventQueue, StoredListsEveryEventOnce) {
  EventQueue q;
  std::mt19937_64 rng(5);
  std::vector<std::uint32_t> seen(5000, 0);
  for (std::uint32_t i = 0; i < 5000; ++i) q.push(contact(static_cast<double>(rng() % 100000), i, 6000));
  for (int k = 0; k < 100; ++k) seen[q.pop().cluster_a] += 1;  // some in the heap, some still listed
  for (std::size_t i = 0; i < q.size(); ++i) seen[q.stored(i).cluster_a] += 1;
  for (const std::uint32_t count : seen) ASSERT_EQ(count, 1u);
}

}  // namespace
}  // namespace fractal
