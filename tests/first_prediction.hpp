// A first prediction's progress reports, as the tests of the gas and of the cluster engine
// record and check them: options that record them, options that interrupt the run at the
// first one, and the checks of a whole first prediction's reports.
#pragma once

#include <gtest/gtest.h>

#include <atomic>
#include <cstddef>
#include <vector>

#include "fractal/simulation.hpp"

namespace fractal::testing_first_prediction {

// `options` with every report recorded in `reports`.
inline SimulationOptions recording(SimulationOptions options, std::vector<Progress>& reports) {
  options.progress = [&reports](const Progress& p) { reports.push_back(p); };
  return options;
}

// `options` with an interrupt that `stop` holds, set at the first report; `reports` counts
// them all.
inline SimulationOptions interrupted_at_first_report(SimulationOptions options, std::atomic<bool>& stop,
                                                     std::size_t& reports) {
  options.interrupt = &stop;
  options.progress = [&stop, &reports](const Progress&) {
    if (++reports == 1) stop = true;
  };
  return options;
}

// `reports` are a whole first prediction's of `clusters` in `phase`, before any event: each of
// its `passes` passes in order, reporting `predicted` after each step.
inline void expect_first_prediction(const std::vector<Progress>& reports, const char* phase, std::size_t clusters,
                                    int passes, const std::vector<std::size_t>& predicted) {
  ASSERT_EQ(reports.size(), predicted.size() * static_cast<std::size_t>(passes));
  for (std::size_t k = 0; k < reports.size(); ++k) {
    SCOPED_TRACE("report " + std::to_string(k));
    EXPECT_STREQ(reports[k].phase, phase);
    EXPECT_EQ(reports[k].passes, passes);
    EXPECT_EQ(reports[k].pass, static_cast<int>(k / predicted.size()) + 1);
    EXPECT_EQ(reports[k].predicted, predicted[k % predicted.size()]);
    EXPECT_EQ(reports[k].clusters, clusters);
    EXPECT_EQ(reports[k].events, 0u);
  }
}

}  // namespace fractal::testing_first_prediction
