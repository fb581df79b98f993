// Calendar queue. The bucket width adapts once a year from the observed rate of pops, so the
// buckets hold a few events each whether the run is in its busy start or its slow end.
#include "fractal/calendar_queue.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <stdexcept>

namespace fractal {

namespace {
constexpr std::size_t kMinBuckets = 1024;
constexpr double kEventsPerBucket = 3.0;
constexpr std::size_t kMaxBucket = 256;

bool later(const Event& x, const Event& y) { return precedes(y, x); }
}  // namespace

CalendarQueue::CalendarQueue() : buckets_(kMinBuckets) {}

std::size_t CalendarQueue::bucket_of(double time) const {
  const double k = std::floor((time - year_start_) / width_);
  if (!(k < static_cast<double>(buckets_.size()))) return buckets_.size();  // overflow (or NaN)
  return k < static_cast<double>(current_) ? current_ : static_cast<std::size_t>(k);
}

void CalendarQueue::push(const Event& e) {
  if (!std::isfinite(e.time)) throw std::logic_error("calendar queue: event time is not finite");
  ++size_;
  const std::size_t k = bucket_of(e.time);
  if (k >= buckets_.size()) {
    overflow_.push_back(e);
    std::push_heap(overflow_.begin(), overflow_.end(), later);
  } else if (k == current_) {
    buckets_[k].push_back(e);
    std::push_heap(buckets_[k].begin(), buckets_[k].end(), later);
  } else {
    buckets_[k].push_back(e);
  }
}

const Event& CalendarQueue::top() {
  advance();
  return buckets_[current_].front();
}

Event CalendarQueue::pop() {
  advance();
  auto& bucket = buckets_[current_];
  std::pop_heap(bucket.begin(), bucket.end(), later);
  const Event e = bucket.back();
  bucket.pop_back();
  --size_;
  ++popped_this_year_;
  last_pop_time_ = e.time;
  return e;
}

void CalendarQueue::advance() {
  while (buckets_[current_].empty()) {
    if (++current_ == buckets_.size()) {
      // A year is over: adapt the width to the pops seen in it.
      const double span = width_ * static_cast<double>(buckets_.size());
      const double width = popped_this_year_ > 0 ? kEventsPerBucket * span / static_cast<double>(popped_this_year_)
                                                 : 2.0 * width_;
      regrid(year_start_ + span, width);
      continue;
    }
    auto& bucket = buckets_[current_];
    if (bucket.size() > kMaxBucket) {
      // Too dense (the width was set for a slower part of the run): re-grid from here with
      // a width that gives this bucket's events a few buckets each.
      double lo = bucket.front().time, hi = lo;
      for (const Event& e : bucket) {
        lo = std::min(lo, e.time);
        hi = std::max(hi, e.time);
      }
      if (hi > lo) {
        regrid(year_start_ + width_ * static_cast<double>(current_),
               kEventsPerBucket * (hi - lo) / static_cast<double>(bucket.size()));
        continue;
      }
    }
    std::make_heap(bucket.begin(), bucket.end(), later);
  }
}

void CalendarQueue::regrid(double start, double width) {
  for (auto& bucket : buckets_) {
    overflow_.insert(overflow_.end(), bucket.begin(), bucket.end());
    bucket.clear();
  }
  std::make_heap(overflow_.begin(), overflow_.end(), later);
  width_ = std::max(width, 1e-300);
  buckets_.resize(std::max(kMinBuckets, std::bit_ceil(size_ / 2 + 1)));
  const double span = width_ * static_cast<double>(buckets_.size());
  if (!overflow_.empty() && overflow_.front().time >= start + span) {
    start = overflow_.front().time;  // nothing in the coming year: jump to the next event
  }
  year_start_ = start;
  current_ = 0;
  popped_this_year_ = 0;
  while (!overflow_.empty()) {
    const std::size_t k = bucket_of(overflow_.front().time);
    if (k >= buckets_.size()) break;
    std::pop_heap(overflow_.begin(), overflow_.end(), later);
    buckets_[k].push_back(overflow_.back());
    overflow_.pop_back();
  }
  std::make_heap(buckets_[0].begin(), buckets_[0].end(), later);
}

}  // namespace fractal
