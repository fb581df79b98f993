// The event queue pops in the total order (time, kind, lower cluster, higher cluster,
// particles), so simultaneous events come out the same way every run.
#include "fractal/event_queue.hpp"

#include <gtest/gtest.h>

#include <random>

namespace fractal {
namespace {

Event contact(double t, std::uint32_t a, std::uint32_t b, std::uint32_t pa = 0, std::uint32_t pb = 0) {
  return {t, a, b, pa, pb, 0, 0, EventKind::contact};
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
  q.push({1.0, 0, UINT32_MAX, 0, 0, 0, 0, EventKind::refresh});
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

}  // namespace
}  // namespace fractal
