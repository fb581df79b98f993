// Progress on stderr for runs longer than about a second: one line redrawn in place on a
// terminal, a line every ten seconds otherwise (logs stay readable). Before a phase's first
// event, the first prediction's progress; from its first events on, the events a second
// since the last line (the first line of a phase counts from its first events).
#pragma once

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string_view>

#include "fractal/simulation.hpp"

namespace fractal::cli {

class ProgressLine {
 public:
  explicit ProgressLine(bool enabled)
      : enabled_(enabled), terminal_(::isatty(STDERR_FILENO) == 1), start_(Clock::now()), last_(start_) {}

  void update(const Progress& p) {
    if (!enabled_) return;
    const auto now = Clock::now();
    const bool thermalize = std::string_view(p.phase) == "thermalize";
    if (p.passes == 0 && !counting_) {
      // A phase's first events: the rate counts from here, not from its start (which holds
      // its first predictions) nor from the phase before.
      counting_ = true;
      last_ = now;
      last_events_ = p.events;
      return;
    }
    const double since_last = seconds(now - last_);
    if (since_last < (terminal_ ? 1.0 : 10.0)) return;
    last_ = now;
    if (p.passes != 0) {
      char pass[32] = "";
      if (p.passes > 1) std::snprintf(pass, sizeof pass, " (pass %d of %d)", p.pass, p.passes);
      std::fprintf(stderr, "%s%-10s  first contacts: %zu of %zu %s predicted%s  elapsed %.0f s%s", terminal_ ? "\r" : "",
                   p.phase, p.predicted, p.clusters, thermalize ? "particles" : "clusters", pass, seconds(now - start_),
                   terminal_ ? "\033[K" : "\n");
    } else {
      const double events_per_second = static_cast<double>(p.events - last_events_) / since_last;
      last_events_ = p.events;
      std::fprintf(stderr, "%s%-10s  time %-11.4g  clusters %-9zu  %s %-11llu  %.3g events/s  elapsed %.0f s%s",
                   terminal_ ? "\r" : "", p.phase, p.time, p.clusters, thermalize ? "collisions" : "merges",
                   static_cast<unsigned long long>(p.collisions), events_per_second, seconds(now - start_),
                   terminal_ ? "\033[K" : "\n");
    }
    std::fflush(stderr);
    drawn_ = terminal_;
  }

  // Ends a phase: starts counting events afresh and moves off a redrawn line.
  void finish_phase() {
    counting_ = false;
    if (drawn_) std::fputc('\n', stderr);
    drawn_ = false;
  }

 private:
  using Clock = std::chrono::steady_clock;
  static double seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }
  bool enabled_;
  bool terminal_;
  bool drawn_ = false;
  Clock::time_point start_;
  Clock::time_point last_;
  std::uint64_t last_events_ = 0;
  bool counting_ = false;  // the phase's events have started: last_ and last_events_ are their base
};

}  // namespace fractal::cli
