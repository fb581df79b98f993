#include "fractal/particle_event_calendar.hpp"

#include <bit>
#include <stdexcept>
#include <string>

namespace fractal {

namespace {

// Events that the current bucket holds on average, and the ring's reach in mean horizons
// (the time from the earliest event to a particle's own, averaged at assign()). Wider
// buckets make the current heap deeper, a shorter ring sends more events through the far
// heap; neither changes the order of events.
constexpr double kEventsPerBucket = 16.0;
constexpr double kRingHorizons = 4.0;
constexpr std::size_t kMinRing = 16;
// Groups of buckets in the ring at most: their lists' newest chunks (one line each in use)
// and heads, about 70 KB, stay in the cache.
constexpr std::size_t kMaxGroups = 1024;
// Bucket numbers stay exact integers in a double: past kMaxBucket the calendar starts over
// with a width that puts the earliest event at kRestartBucket.
constexpr double kMaxBucket = 0x1p50;
constexpr double kRestartBucket = 0x1p40;
// The far heap is purged of stale entries once it holds more than max(this, an eighth of the
// particles with finite events at assign()). (With half of them, the far heap of a dense gas,
// N = 10^6 at nu = 0.78, reached 430 000 entries, and the calendar 55 MB, against 49 MB: the
// gas phase holds that run's peak, within a few MB of 300.)
constexpr std::size_t kMinFarLimit = 1024;
constexpr std::size_t kFarLimitShare = 8;

}  // namespace

void ParticleEventCalendar::start_over(std::size_t n, double earliest, std::size_t finite, double horizon) {
  // Events come due at about finite / horizon per unit time.
  width_ = horizon > 0.0 ? kEventsPerBucket * horizon / static_cast<double>(finite) : 1.0;
  if (!(width_ > 0.0) || !std::isfinite(width_)) width_ = 1.0;  // an underflow: any width is exact
  if (finite > 0 && earliest / width_ > kMaxBucket) width_ = earliest / kRestartBucket;
  // (A width so small that its reciprocal overflows: any width is exact.)
  if (!std::isfinite(1.0 / width_)) width_ = 1.0;
  per_width_ = 1.0 / width_;
  std::size_t ring = kMinRing;
  const double wanted = kRingHorizons * static_cast<double>(finite) / kEventsPerBucket;
  while (static_cast<double>(ring) < wanted) ring *= 2;
  // The ring's buckets in groups: at most kMaxGroups of them, as few buckets a group as that allows.
  std::size_t per_group = 1;
  while (ring / per_group > kMaxGroups) per_group *= 2;
  group_shift_ = static_cast<std::uint32_t>(std::countr_zero(per_group));
  fine_.assign(per_group, Bucket{});
  fine_mask_ = per_group - 1;
  groups_.assign(ring / per_group, Bucket{});
  group_mask_ = groups_.size() - 1;
  ring_entries_ = 0;
  fine_pool_.reset();
  group_pool_.reset();
  now_.clear();
  far_.clear();
  generation_.assign(n, 0);
  far_limit_ = std::max<std::size_t>(kMinFarLimit, finite / kFarLimitShare);  // (a strip's calendar: its own particles)
  // (Negative times, which the gas never makes, all fall into the current bucket.)
  current_ = finite > 0 && earliest > 0.0 ? static_cast<std::uint64_t>(bucket_of(earliest)) : 0;
  group_ = current_ >> group_shift_;
}

bool ParticleEventCalendar::advance() {
  if (ring_entries_ > 0) {
    // The next bucket of the current group that holds entries; else the next group that
    // does, whose entries then go to its buckets (stale ones dropped, so it may be empty).
    for (;;) {  // now_ holds at most the top here
      const std::uint64_t end = (group_ + 1) << group_shift_;
      std::uint64_t b = current_ + 1;
      while (b < end && fine_[b & fine_mask_].head == kNoChunk) ++b;
      if (b < end) {
        current_ = b;
        break;
      }
      if (ring_entries_ == 0) return advance();  // the groups' entries were all stale
      std::uint64_t g = group_ + 1;  // a group within the ring holds entries
      for (std::size_t looked = 1; groups_[g & group_mask_].head == kNoChunk; ++g) {
        if (++looked > groups_.size()) throw std::logic_error("ParticleEventCalendar: ring entries miscounted");
      }
      if (static_cast<double>(g << group_shift_) > kMaxBucket) {
        assign(events());  // a fresh width for times this late
        return true;
      }
      enter_group(g);
      if (!now_.empty()) break;  // its first bucket's events
    }
  } else {
    while (!far_.empty() && !live(far_.front())) {
      std::pop_heap(far_.begin(), far_.end(), later);
      far_.pop_back();
    }
    if (far_.empty() || !std::isfinite(far_.front().event.time)) return false;
    const double b = bucket_of(far_.front().event.time);
    if (!(b <= kMaxBucket)) {
      assign(events());  // a fresh width for times this late
      return true;
    }
    current_ = static_cast<std::uint64_t>(b);
    group_ = current_ >> group_shift_;
    take_far();
  }
  drain(current_);
  return true;
}

// Makes g the current group, at its first bucket: its live entries go to their buckets, and
// the far events that the ring now reaches come in.
void ParticleEventCalendar::enter_group(std::uint64_t g) {
  group_ = g;
  current_ = g << group_shift_;
  Bucket& list = groups_[g & group_mask_];
  std::uint64_t moved = 0;
  group_pool_.drain(list, [&](const Queued& q) {
    ++moved;
    if (!live(q)) return;
    const std::uint64_t b = static_cast<std::uint64_t>(bucket_of(q.event.time));
    if (b == current_) {
      now_.push_back(q);  // made a heap by drain()
    } else {
      fine_pool_.append(fine_[b & fine_mask_], q);
      ++ring_entries_;
    }
  }, [this](const Queued& q) { fetch_generation(q); });
  ring_entries_ -= moved;
  make_now();
  take_far();
}

void ParticleEventCalendar::take_far() {
  const double limit = reach();
  while (!far_.empty() && bucket_of(far_.front().event.time) < limit) {
    std::pop_heap(far_.begin(), far_.end(), later);
    const Queued q = far_.back();
    far_.pop_back();
    if (live(q)) place(q.event, q.generation, q.hint);
  }
}

void ParticleEventCalendar::drop_stale_far() {
  std::erase_if(far_, [this](const Queued& q) { return !live(q); });
  std::make_heap(far_.begin(), far_.end(), later);
  far_limit_ = std::max(far_limit_, 2 * far_.size());
}

void ParticleEventCalendar::drain(std::uint64_t bucket) {
  std::uint64_t count = 0;
  fine_pool_.drain(fine_[bucket & fine_mask_], [&](const Queued& q) {
    ++count;
    if (live(q)) now_.push_back(q);
  }, [this](const Queued& q) { fetch_generation(q); });
  ring_entries_ -= count;
  make_now();
  // The next bucket's newest chunk, ready when this bucket is done.
  const Bucket& after = fine_[(bucket + 1) & fine_mask_];
  if (after.head != kNoChunk && bucket + 1 < ((group_ + 1) << group_shift_)) __builtin_prefetch(&fine_pool_[after.head]);
}

std::vector<ParticleEvent> ParticleEventCalendar::events() const {
  std::vector<Entry> out(generation_.size(), sentinel_);
  for (std::uint32_t p = 0; p < out.size(); ++p) out[p].owner = p;
  const auto take = [&](const Queued& q) {
    if (live(q)) out[q.event.owner] = q.event;
  };
  for (const Queued& q : now_) take(q);
  for (const Queued& q : far_) take(q);
  for_each_in_ring([&](const Queued& q) { take(q); });
  return out;
}

void ParticleEventCalendar::validate() const {
  const auto fail = [](const std::string& what) { throw std::logic_error("ParticleEventCalendar: " + what); };
  std::vector<std::uint32_t> seen(generation_.size(), 0);
  const auto count = [&](const Queued& q) {
    if (q.event.owner >= generation_.size()) fail("entry of an unknown particle");
    if (q.generation > generation_[q.event.owner]) fail("entry from a future generation");
    if (live(q)) ++seen[q.event.owner];
  };
  if (!std::is_heap(now_.begin(), now_.end(), later) || !std::is_heap(far_.begin(), far_.end(), later)) {
    fail("heap order broken");
  }
  for (const Queued& q : now_) {
    count(q);
    if (bucket_of(q.event.time) > static_cast<double>(current_)) fail("a later bucket's event in the current one");
  }
  const double limit = reach();
  for (const Queued& q : far_) {
    count(q);
    if (live(q) && bucket_of(q.event.time) < limit) fail("a far event within the ring");
  }
  std::uint64_t in_ring = 0;
  const double end = group_end();
  for (std::uint64_t slot = 0; slot < fine_.size(); ++slot) {
    fine_pool_.for_each(fine_[slot], [&](const Queued& q) {
      ++in_ring;
      count(q);
      const double b = bucket_of(q.event.time);
      if (!(b > static_cast<double>(current_) && b < end) || (static_cast<std::uint64_t>(b) & fine_mask_) != slot) {
        fail("an event in the wrong bucket");
      }
    });
  }
  for (std::uint64_t slot = 0; slot < groups_.size(); ++slot) {
    group_pool_.for_each(groups_[slot], [&](const Queued& q) {
      ++in_ring;
      count(q);
      const double b = bucket_of(q.event.time);
      if (!(b >= end && b < limit) || ((static_cast<std::uint64_t>(b) >> group_shift_) & group_mask_) != slot) {
        fail("an event in the wrong group");
      }
    });
  }
  if (in_ring != ring_entries_) fail("ring entry count broken");
  for (std::size_t p = 0; p < seen.size(); ++p) {
    if (seen[p] > 1) fail("particle " + std::to_string(p) + " has " + std::to_string(seen[p]) + " live events");
  }
  if (!now_.empty() && !live(now_.front())) fail("stale top");
  for (const Entry& e : events()) {
    if (now_.empty() ? std::isfinite(e.time) : e.before(top())) fail("an event earlier than the top");
  }
}

}  // namespace fractal
