// The calendar queue pops exactly the sequence a binary heap pops under the total order,
// through busy and slow stretches, ties, far-future events and interleaved pushes.
#include "fractal/calendar_queue.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

namespace fractal {
namespace {

TEST(CalendarQueue, PopsTheSameSequenceAsTheHeap) {
  CalendarQueue calendar;
  EventQueue heap;
  std::mt19937_64 rng(5);
  auto uniform = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  double now = 0.0;
  auto push = [&](const Event& e) {
    calendar.push(e);
    heap.push(e);
  };
  std::uint32_t id = 0;
  for (int i = 0; i < 20000; ++i) push({uniform() * 10.0, id++, 0, 0, 0, 0, 0, EventKind::contact});
  for (int step = 0; step < 400000; ++step) {
    ASSERT_EQ(calendar.empty(), heap.empty());
    if (heap.empty()) break;
    const Event a = calendar.pop();
    const Event b = heap.pop();
    ASSERT_EQ(a.time, b.time) << step;
    ASSERT_EQ(a.cluster_a, b.cluster_a) << step;
    ASSERT_EQ(a.kind, b.kind) << step;
    now = a.time;
    // The rate of events slows down by orders of magnitude over the run, with ties, events
    // at exactly `now` and rare far-future ones.
    const double scale = 1.0 + 0.01 * now;
    const int pushes = step < 300000 ? 1 : 0;
    for (int k = 0; k < pushes; ++k) {
      const double r = uniform();
      double t = now + scale * uniform();
      if (r < 0.05) t = now;
      if (r > 0.999) t = now + 1e9 * uniform();
      push({t, id++ % 7, 1, 2, 3, 0, 0, r < 0.5 ? EventKind::contact : EventKind::refresh});
    }
  }
  EXPECT_TRUE(calendar.empty());
}

TEST(CalendarQueue, RejectsTimesThatAreNotFinite) {
  CalendarQueue q;
  EXPECT_THROW(q.push({std::numeric_limits<double>::infinity(), 1, 0, 0, 0, 0, 0, EventKind::refresh}),
               std::logic_error);
}

TEST(CalendarQueue, ManyEventsAtOneInstantStayInTotalOrder) {
  CalendarQueue q;
  for (std::uint32_t i = 0; i < 5000; ++i) q.push({1.0, 5000 - i, 0, 0, 0, 0, 0, EventKind::contact});
  q.push({0.5, 9, 0, 0, 0, 0, 0, EventKind::refresh});
  EXPECT_EQ(q.pop().time, 0.5);
  for (std::uint32_t i = 1; i <= 5000; ++i) EXPECT_EQ(q.pop().cluster_a, i);
  EXPECT_TRUE(q.empty());
}

}  // namespace
}  // namespace fractal
