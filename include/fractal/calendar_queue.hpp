// The future event list as a calendar queue (Brown 1988; the bucket-plus-overflow layout of
// Smallenburg's EDMD): a "year" of B buckets of width w covers the near future, later events
// wait in an overflow heap. Only the current bucket is kept ordered (a small binary heap).
// Invariant: pops follow exactly the total order of `precedes` (a bucket index is a
// monotone function of time), so it replaces the binary heap without changing any result;
// push and pop cost O(1) on average and touch little memory.
#pragma once

#include <cstdint>
#include <vector>

#include "fractal/event_queue.hpp"

namespace fractal {

class CalendarQueue {
 public:
  CalendarQueue();

  bool empty() const { return size_ == 0; }
  std::size_t size() const { return size_; }
  void reserve(std::size_t) {}
  void push(const Event& e);
  // The earliest event; the queue must not be empty.
  const Event& top();
  Event pop();

 private:
  std::size_t bucket_of(double time) const;
  void advance();  // makes the current bucket non-empty
  // Re-buckets every event into a year starting at `start` (or at the next event, when the
  // year would be empty) with buckets of `width`.
  void regrid(double start, double width);

  std::vector<std::vector<Event>> buckets_;
  std::vector<Event> overflow_;  // a binary heap by time order
  std::size_t current_ = 0;      // bucket being drained, kept as a heap
  double year_start_ = 0.0;
  double width_ = 1.0;
  std::size_t size_ = 0;
  std::size_t popped_this_year_ = 0;
  double last_pop_time_ = 0.0;
};

}  // namespace fractal
