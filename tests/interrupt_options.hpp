// Options that interrupt a run at its first progress report (a first prediction's, before
// any event): shared by the tests of the gas and of the cluster engine.
#pragma once

#include <atomic>
#include <cstddef>

#include "fractal/simulation.hpp"

namespace fractal::testing_interrupt {

// `options` with an interrupt that `stop` holds, set at the first report; `reports` counts
// them all.
inline SimulationOptions at_first_report(SimulationOptions options, std::atomic<bool>& stop, std::size_t& reports) {
  options.interrupt = &stop;
  options.progress = [&stop, &reports](const Progress&) {
    if (++reports == 1) stop = true;
  };
  return options;
}

}  // namespace fractal::testing_interrupt
