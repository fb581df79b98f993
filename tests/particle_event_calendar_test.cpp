// The calendar queue of the elastic phase: after any sequence of updates its top is the
// earliest live entry under ParticleEvent::before, whatever buckets, ring and far heap the
// entries went through, and its bookkeeping (one live entry per particle) holds.
#include "fractal/particle_event_calendar.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <limits>
#include <random>
#include <vector>

namespace fractal {
namespace {

using Entry = ParticleEvent;
constexpr double kInfinity = std::numeric_limits<double>::infinity();

Entry earliest(const std::vector<Entry>& entries) {
  return *std::min_element(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.before(b); });
}

std::uint32_t random_partner(std::mt19937_64& rng, std::uint32_t owner, std::uint32_t n) {
  const std::uint32_t partner = rng() % 3 == 0 ? Entry::kNoPartner : static_cast<std::uint32_t>(rng() % n);
  return partner == owner ? Entry::kNoPartner : partner;
}

// A new event some time after `now`: mostly near (the current bucket and the ring), some
// far beyond the ring, some never, and times on a coarse grid so that many entries tie.
Entry next_event(std::mt19937_64& rng, std::uint32_t owner, std::uint32_t n, double now) {
  const auto kind = rng() % 20;
  double time;
  if (kind == 0) {
    time = kInfinity;
  } else if (kind == 1) {
    time = now + static_cast<double>(rng() % 100000);
  } else if (kind < 5) {
    time = now;  // due at once: ties with the top
  } else {
    time = std::floor(now) + static_cast<double>(rng() % 40) * 0.25;
    time = std::max(time, now);
  }
  return {time, owner, random_partner(rng, owner, n)};
}

void expect_top(const ParticleEventCalendar& calendar, const std::vector<Entry>& current, const char* where, int step) {
  const Entry expected = earliest(current);
  if (std::isfinite(expected.time)) {
    ASSERT_EQ(calendar.top().owner, expected.owner) << where << ", step " << step;
    ASSERT_EQ(calendar.top().partner, expected.partner) << where << ", step " << step;
    ASSERT_EQ(calendar.top().time, expected.time) << where << ", step " << step;
  } else {
    ASSERT_FALSE(std::isfinite(calendar.top().time)) << where << ", step " << step;
  }
}

TEST(ParticleEventCalendar, TopIsTheEarliestLiveEventThroughTheEventLoopsUpdates) {
  for (const std::uint32_t n : {1u, 2u, 3u, 5u, 17u, 1000u}) {
    std::mt19937_64 rng(n);
    std::vector<Entry> current(n);
    for (std::uint32_t p = 0; p < n; ++p) current[p] = next_event(rng, p, n, 0.0);
    ParticleEventCalendar calendar;
    calendar.assign(current);
    for (int step = 0; step < 4000; ++step) {
      if (step % 97 == 0) calendar.validate();
      expect_top(calendar, current, "n", step);
      const Entry top = calendar.top();
      if (!std::isfinite(top.time)) {
        // Nothing left: restart everybody from the latest finite time.
        for (std::uint32_t p = 0; p < n; ++p) current[p] = next_event(rng, p, n, static_cast<double>(step));
        calendar.assign(current);
        continue;
      }
      // As in the gas: the top's owner gets its next event, after a collision its partner
      // too; sometimes any other particle.
      current[top.owner] = next_event(rng, top.owner, n, top.time);
      calendar.update(current[top.owner]);
      if (top.partner != Entry::kNoPartner) {
        current[top.partner] = next_event(rng, top.partner, n, top.time);
        calendar.update(current[top.partner]);
      }
      if (rng() % 5 == 0) {
        const auto other = static_cast<std::uint32_t>(rng() % n);
        current[other] = next_event(rng, other, n, top.time);
        calendar.update(current[other]);
      }
      if (step % 1000 == 999) calendar.assign(current);  // as after a load: same order
    }
    calendar.validate();
    const std::vector<Entry> events = calendar.events();
    for (std::uint32_t p = 0; p < n; ++p) {
      EXPECT_EQ(events[p].time, current[p].time);
      EXPECT_EQ(events[p].partner, current[p].partner);
    }
  }
}

// Enough particles for a ring of groups of several buckets (50 000 events: 16 buckets a
// group), so that events go through a group's list, then its buckets' lists, then the
// current heap; times spread over the whole ring, with ties, far and never events.
TEST(ParticleEventCalendar, ManyEventsGoThroughGroupsAndTheirBucketsInOrder) {
  const std::uint32_t n = 50000;
  std::mt19937_64 rng(5);
  const auto spread = [&](std::uint32_t owner, double now) {
    const auto kind = rng() % 50;
    double time;
    if (kind == 0) {
      time = kInfinity;
    } else if (kind == 1) {
      time = now + 1e7 + static_cast<double>(rng() % 1000);  // beyond the ring
    } else if (kind < 5) {
      time = now;
    } else {
      time = now + static_cast<double>(rng() % 400000) * 0.01;  // ties on a grid of 0.01
    }
    return Entry{time, owner, random_partner(rng, owner, n)};
  };
  std::vector<Entry> current(n);
  for (std::uint32_t p = 0; p < n; ++p) current[p] = spread(p, 0.0);
  ParticleEventCalendar calendar;
  calendar.assign(current);
  double last = 0.0;
  for (int step = 0; step < 3000; ++step) {
    if (step % 500 == 0) calendar.validate();
    expect_top(calendar, current, "groups", step);
    const Entry top = calendar.top();
    ASSERT_TRUE(std::isfinite(top.time));
    ASSERT_GE(top.time, last) << step;
    last = top.time;
    current[top.owner] = spread(top.owner, top.time);
    calendar.update(current[top.owner], top.owner);
    if (top.partner != Entry::kNoPartner) {
      current[top.partner] = spread(top.partner, top.time);
      calendar.update(current[top.partner]);
    }
  }
  calendar.validate();
  const std::vector<Entry> events = calendar.events();
  for (std::uint32_t p = 0; p < n; ++p) {
    ASSERT_EQ(events[p].time, current[p].time) << p;
    ASSERT_EQ(events[p].partner, current[p].partner) << p;
  }
}

// Far events replaced again and again (as in a dense gas) leave stale entries in the far
// heap; it drops them once it holds more than 1024 (for n <= 2048), and the order holds.
TEST(ParticleEventCalendar, ReplacedFarEventsAreDroppedAndTheOrderHolds) {
  const std::uint32_t n = 40;
  std::mt19937_64 rng(11);
  std::vector<Entry> current(n);
  for (std::uint32_t p = 0; p < n; ++p) current[p] = {static_cast<double>(p % 4), p, Entry::kNoPartner};
  ParticleEventCalendar calendar;
  calendar.assign(current);
  std::size_t most_far = 0;
  double now = 0.0;
  for (int step = 0; step < 20000; ++step) {
    expect_top(calendar, current, "far", step);
    if (step % 997 == 0) calendar.validate();
    // Particles 0 to 9 always hold near events, so the top never jumps to the far ones.
    const auto p = static_cast<std::uint32_t>(10 + rng() % (n - 10));
    if (rng() % 8 == 0) {
      // Now and then the top comes due and its owner gets a near event.
      const Entry top = calendar.top();
      now = top.time;
      current[top.owner] = {now + static_cast<double>(rng() % 4), top.owner, Entry::kNoPartner};
      calendar.update(current[top.owner]);
    } else {
      current[p] = {now + 1e6 + static_cast<double>(rng() % 1000), p, Entry::kNoPartner};
      calendar.update(current[p]);
    }
    most_far = std::max(most_far, calendar.far_entries());
  }
  calendar.validate();
  EXPECT_LE(most_far, 1025u);  // about 17 500 far updates went in
  EXPECT_GT(most_far, 500u);
}

// runner_up() names the event that comes due next, as long as only the tops are replaced
// (by later events): what the gas prefetches.
TEST(ParticleEventCalendar, RunnerUpComesDueNext) {
  const std::uint32_t n = 200;
  std::vector<Entry> current(n);
  for (std::uint32_t p = 0; p < n; ++p) current[p] = {static_cast<double>(p % 7) + 0.25 * (p % 3), p, Entry::kNoPartner};
  ParticleEventCalendar calendar;
  calendar.assign(current);
  std::vector<Entry> tops, next;
  std::size_t known = 0;
  for (std::uint32_t step = 0; step < 150; ++step) {
    tops.push_back(calendar.top());
    const Entry* one = calendar.runner_up();
    next.push_back(one != nullptr ? *one : Entry{-1.0, Entry::kNoPartner, Entry::kNoPartner});
    known += one != nullptr ? 1 : 0;
    calendar.update({1e6 + step, calendar.top().owner, Entry::kNoPartner});
  }
  calendar.validate();
  EXPECT_GT(known, 100u);
  for (std::size_t k = 0; k + 1 < tops.size(); ++k) {
    if (next[k].owner == Entry::kNoPartner) continue;
    EXPECT_EQ(next[k].owner, tops[k + 1].owner) << k;
    EXPECT_EQ(next[k].time, tops[k + 1].time) << k;
    EXPECT_NE(next[k].owner, tops[k].owner) << k;
  }
}

// Thousands of events in one bucket, which becomes the current heap at once when the bucket
// comes up (made a heap in one go, not event by event): they come out in order, ties
// included, and the heap stays valid while they are taken one at a time.
TEST(ParticleEventCalendar, AFullBucketComesOutInOrder) {
  const std::uint32_t n = 4001;
  std::mt19937_64 rng(11);
  std::vector<Entry> current(n);
  current[0] = {0.0, 0, Entry::kNoPartner};  // the first bucket's; the rest lie in one later bucket
  for (std::uint32_t p = 1; p < n; ++p) {
    current[p] = {1.0 + static_cast<double>(rng() % 500) * 1e-12, p, random_partner(rng, p, n)};
  }
  ParticleEventCalendar calendar;
  calendar.assign(current);
  std::vector<Entry> expected(current.begin(), current.end());
  std::sort(expected.begin(), expected.end(), [](const Entry& a, const Entry& b) { return a.before(b); });
  for (std::uint32_t k = 0; k < n; ++k) {
    if (k % 400 == 0) calendar.validate();
    const Entry top = calendar.top();
    ASSERT_EQ(top.owner, expected[k].owner) << k;
    ASSERT_EQ(top.partner, expected[k].partner) << k;
    ASSERT_EQ(top.time, expected[k].time) << k;
    calendar.update({kInfinity, top.owner, Entry::kNoPartner});  // taken: no event left
  }
  EXPECT_FALSE(std::isfinite(calendar.top().time));
}

// A hint travels with its event through the ring, the far heap and the current bucket:
// top_hint() and runner_up_hint() are the hints given with those events, whatever else was
// updated in between (what the gas prefetches with them). The runner-up may be a replaced
// event not yet dropped; its hint is still its own (0 for those of assign()).
TEST(ParticleEventCalendar, HintsStayWithTheirEvents) {
  const std::uint32_t n = 300;
  std::vector<Entry> current(n);
  for (std::uint32_t p = 0; p < n; ++p) current[p] = {0.5 * (p % 11), p, Entry::kNoPartner};
  const std::vector<Entry> assigned = current;
  const auto hint_of = [&](const Entry& e) {
    return e.time == assigned[e.owner].time ? 0u : 7u * e.owner + static_cast<std::uint32_t>(e.time) % 5u;
  };
  ParticleEventCalendar calendar;
  calendar.assign(current);
  for (std::uint32_t p = 0; p < n; ++p) {  // every event replaced once, with its hint
    current[p].time += 1.0 + (p % 4) * 40.0;  // some beyond the ring
    calendar.update(current[p], hint_of(current[p]));
  }
  std::size_t runner_ups = 0, guesses = 0;
  for (std::uint32_t step = 0; step < 600; ++step) {
    const Entry top = calendar.top();
    ASSERT_TRUE(std::isfinite(top.time));
    EXPECT_EQ(calendar.top_hint(), hint_of(top)) << step;
    if (const Entry* next = calendar.runner_up()) {
      EXPECT_EQ(calendar.runner_up_hint(), hint_of(*next)) << step;
      ++runner_ups;
      // The guess after the runner-up: another event, no earlier, with its own hint.
      std::uint32_t hint = 12345;
      if (const Entry* after = calendar.after_runner_up(hint)) {
        EXPECT_EQ(hint, hint_of(*after)) << step;
        EXPECT_NE(after, next) << step;
        EXPECT_FALSE(after->before(*next)) << step;
        EXPECT_FALSE(after->before(top)) << step;
        ++guesses;
      }
    }
    current[top.owner].time += 3.0 + (step % 13);
    calendar.update(current[top.owner], hint_of(current[top.owner]));
  }
  calendar.validate();
  EXPECT_GT(runner_ups, 400u);
  EXPECT_GT(guesses, 200u);
}

TEST(ParticleEventCalendar, NeverEventsOnlyGiveANeverTop) {
  ParticleEventCalendar calendar;
  calendar.assign({{kInfinity, 0, Entry::kNoPartner}, {kInfinity, 1, Entry::kNoPartner}});
  EXPECT_FALSE(std::isfinite(calendar.top().time));
  EXPECT_EQ(calendar.runner_up(), nullptr);
  calendar.update({3.0, 1, 0});
  EXPECT_EQ(calendar.top().time, 3.0);
  EXPECT_EQ(calendar.top().owner, 1u);
  calendar.validate();
}

// A never event without a partner is not stored (a strip's calendar gives it to every
// particle of the other strips): nothing in the far heap, events() still lists it, and
// updating a particle to it takes its event out.
TEST(ParticleEventCalendar, NeverEventsWithoutAPartnerAreNotStored) {
  ParticleEventCalendar calendar;
  std::vector<Entry> entries;
  for (std::uint32_t p = 0; p < 5000; ++p) entries.push_back({p % 2 == 0 ? 1.0 + p : kInfinity, p, Entry::kNoPartner});
  calendar.assign(entries);
  EXPECT_EQ(calendar.far_entries(), 0u);
  calendar.validate();
  const std::vector<Entry> events = calendar.events();
  for (std::uint32_t p = 0; p < 5000; ++p) {
    EXPECT_EQ(events[p].owner, p);
    EXPECT_EQ(events[p].time, entries[p].time);
    EXPECT_EQ(events[p].partner, Entry::kNoPartner);
  }
  EXPECT_EQ(calendar.top().owner, 0u);
  calendar.update({kInfinity, 0, Entry::kNoPartner});
  EXPECT_EQ(calendar.top().owner, 2u);
  EXPECT_FALSE(std::isfinite(calendar.events()[0].time));
  calendar.update({kInfinity, 7, 3});  // one that names a partner is kept
  EXPECT_EQ(calendar.events()[7].partner, 3u);
  calendar.validate();
}

TEST(ParticleEventCalendar, VeryLateTimesKeepTheirOrder) {
  ParticleEventCalendar calendar;
  calendar.assign({{0.0, 0, Entry::kNoPartner}, {1e-9, 1, Entry::kNoPartner}, {2e-9, 2, Entry::kNoPartner}});
  calendar.update({1e300, 0, Entry::kNoPartner});
  calendar.update({1e299, 1, Entry::kNoPartner});
  calendar.update({1e301, 2, Entry::kNoPartner});
  EXPECT_EQ(calendar.top().owner, 1u);
  calendar.update({kInfinity, 1, Entry::kNoPartner});
  EXPECT_EQ(calendar.top().owner, 0u);
  calendar.validate();
}

TEST(ParticleEventCalendar, AssignRejectsEntriesOutOfOwnerOrder) {
  ParticleEventCalendar calendar;
  EXPECT_THROW(calendar.assign({{1.0, 1, Entry::kNoPartner}, {2.0, 0, Entry::kNoPartner}}), std::logic_error);
}

}  // namespace
}  // namespace fractal
