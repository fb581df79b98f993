// The indexed heap of the elastic phase: after any sequence of updates its top is the
// earliest entry under Entry::before, runner_up() the second, and the line alignment and
// slot index hold.
#include "fractal/particle_event_heap.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

namespace fractal {
namespace {

using Entry = ParticleEventHeap::Entry;

std::vector<Entry> sorted(std::vector<Entry> entries) {
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) { return a.before(b); });
  return entries;
}

// Times from a small set, so that many entries tie and the order falls to the pair.
Entry random_entry(std::mt19937_64& rng, std::uint32_t owner, std::uint32_t n) {
  const double time = static_cast<double>(rng() % 50);
  const std::uint32_t partner = rng() % 3 == 0 ? ParticleEventHeap::kNoPartner : static_cast<std::uint32_t>(rng() % n);
  return {time, owner, partner == owner ? ParticleEventHeap::kNoPartner : partner};
}

TEST(ParticleEventHeap, TopAndRunnerUpFollowTheTotalOrderThroughUpdates) {
  for (const std::uint32_t n : {1u, 2u, 3u, 5u, 17u, 1000u}) {
    std::mt19937_64 rng(n);
    std::vector<Entry> current(n);
    for (std::uint32_t p = 0; p < n; ++p) current[p] = random_entry(rng, p, n);
    ParticleEventHeap heap;
    heap.assign(current);
    for (int step = 0; step < 3000; ++step) {
      heap.validate();
      const std::vector<Entry> expected = sorted(current);
      ASSERT_EQ(heap.top().owner, expected[0].owner) << "n = " << n << ", step " << step;
      const Entry* next = heap.runner_up();
      ASSERT_EQ(next != nullptr, n > 1);
      if (next != nullptr) {
        // runner_up() names the earliest of the top's children: the second entry overall.
        EXPECT_EQ(next->owner, expected[1].owner) << "n = " << n << ", step " << step;
      }
      // The top's owner gets a new event (as after every event), sometimes another one too.
      const std::uint32_t owner = rng() % 4 == 0 ? static_cast<std::uint32_t>(rng() % n) : heap.top().owner;
      current[owner] = random_entry(rng, owner, n);
      current[owner].time += static_cast<double>(step) / 100.0;
      heap.update(current[owner]);
      EXPECT_EQ(heap.of(owner).time, current[owner].time);
    }
  }
}

TEST(ParticleEventHeap, AssignRejectsEntriesOutOfOwnerOrder) {
  ParticleEventHeap heap;
  EXPECT_THROW(heap.assign({{1.0, 1, ParticleEventHeap::kNoPartner}, {2.0, 0, ParticleEventHeap::kNoPartner}}),
               std::logic_error);
}

}  // namespace
}  // namespace fractal
