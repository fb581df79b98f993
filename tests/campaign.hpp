// Randomized campaigns beside the fixed scenes of the exactness tests: each campaign test
// draws its scenes (sizes, packing fractions, layouts, strips, threads) from a seed, so that a
// long run over many seeds can look for the rare scene that the fixed ones miss.
//   FRACTAL_CAMPAIGN=K        scenes per campaign test (default 2: CI runs the code too)
//   FRACTAL_CAMPAIGN_SEED=S   the first scene's seed (default 1); scene k has seed S + k
// A failing scene is reported with the two variables that replay it alone, and ends the test
// (a scene that throws too: run_scenes() catches it). A value that is not a decimal whole
// number stops the test with an error.
#pragma once

#include <gtest/gtest.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>
#include <system_error>

#include "fractal/archive.hpp"
#include "fractal/initial_state.hpp"
#include "fractal/particle_state.hpp"

namespace fractal::testing_campaign {

struct Campaign {
  std::uint64_t scenes = 2;
  std::uint64_t first_seed = 1;
};

inline std::uint64_t campaign_variable(const char* name, std::uint64_t fallback) {
  const char* text = std::getenv(name);
  if (text == nullptr || *text == '\0') return fallback;
  std::uint64_t value = 0;
  const char* end = text + std::strlen(text);
  const auto [stop, error] = std::from_chars(text, end, value, 10);
  if (error != std::errc() || stop != end) {
    throw std::invalid_argument(std::string(name) + " must be a decimal whole number below 2^64, not '" + text + "'");
  }
  return value;
}

inline Campaign campaign() {
  Campaign c;
  c.scenes = campaign_variable("FRACTAL_CAMPAIGN", c.scenes);
  c.first_seed = campaign_variable("FRACTAL_CAMPAIGN_SEED", c.first_seed);
  return c;
}

// What replays scene `seed` alone (for SCOPED_TRACE).
inline std::string replay(std::uint64_t seed) {
  return "replay: FRACTAL_CAMPAIGN=1 FRACTAL_CAMPAIGN_SEED=" + std::to_string(seed);
}

// Runs scene(seed) for each of the campaign's scenes, in order, until one fails. A scene
// that throws fails with its replay line (SCOPED_TRACE is gone by the time an exception
// leaves the test body).
template <class Scene>
void run_scenes(const Campaign& c, Scene&& scene) {
  for (std::uint64_t k = 0; k < c.scenes; ++k) {
    const std::uint64_t seed = c.first_seed + k;  // (wraps past 2^64 - 1, as seeds may)
    SCOPED_TRACE(replay(seed));
    try {
      scene(seed);
    } catch (const std::exception& e) {
      ADD_FAILURE() << replay(seed) << ": " << e.what();
    }
    if (::testing::Test::HasFailure()) return;
  }
}

// Draws from one scene's seed (mt19937_64, our own conversions: the same scenes wherever the
// C library's pow() rounds alike, which log_uniform() uses).
// `salt` keeps the campaigns of different tests apart for the same seed.
class CampaignRng {
 public:
  CampaignRng(std::uint64_t seed, std::uint64_t salt) : engine_(seed * 0x9e37'79b9'7f4a'7c15ULL ^ salt) {}
  std::uint64_t bits() { return engine_(); }
  double uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // log-uniform in [lo, hi): as many scenes per decade.
  double log_uniform(double lo, double hi) { return lo * std::pow(hi / lo, uniform()); }
  // An integer in [lo, hi].
  std::uint64_t between(std::uint64_t lo, std::uint64_t hi) {
    return lo + static_cast<std::uint64_t>(uniform() * static_cast<double>(hi - lo + 1));
  }
  bool chance(double p) { return uniform() < p; }

 private:
  std::mt19937_64 engine_;
};

// N disks on the lattice at packing fraction nu, or at the nearest fraction below it that the
// lattice holds (2 % steps; a lattice whose rows N does not fill holds less than its limit);
// nu becomes the fraction used.
inline ParticleState fitting_lattice(std::size_t n, double& nu, Lattice lattice) {
  for (;; nu *= 0.98) {
    try {
      return make_lattice(n, box_size_for(n, nu), lattice);
    } catch (const InputError&) {
      if (nu < 0.01) throw;
    }
  }
}

// Flips every byte of `bytes` in turn (XOR 0xff) and hands each damaged copy to `load`, which
// returns the loaded object or throws ArchiveError; `run(object)` then runs it, where any
// std::exception is fine (a check's) and only a crash (the sanitizer build sees memory
// errors) or a hang is not. Returns how many copies `load` refused.
template <class Load, class Run>
std::size_t flip_every_byte(const std::string& bytes, Load&& load, Run&& run) {
  std::size_t refused = 0;
  for (std::size_t k = 0; k < bytes.size(); ++k) {
    std::string damaged = bytes;
    damaged[k] = static_cast<char>(damaged[k] ^ 0xff);
    decltype(load(damaged)) loaded;
    try {
      loaded = load(damaged);
    } catch (const ArchiveError&) {
      ++refused;
      continue;
    }
    try {
      run(*loaded);
    } catch (const std::exception&) {
    }
  }
  return refused;
}

}  // namespace fractal::testing_campaign
