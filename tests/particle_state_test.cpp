// The states the engine supports (require_supported), and that Simulation and ElasticGas
// refuse the rest when they are built: a speed component of 1e-300 once hung the narrow
// phase, deaf to signals.
#include "fractal/particle_state.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "fractal/elastic_gas.hpp"
#include "fractal/initial_state.hpp"
#include "fractal/simulation.hpp"

namespace fractal {
namespace {

ParticleState two_disks(Vec2 v0, Vec2 v1) {
  ParticleState s;
  s.box_size = 20.0;
  s.position = {{2.0, 5.0}, {6.0, 5.0}};
  s.velocity = {v0, v1};
  return s;
}

// What require_supported() says of a state or of options ("" when it accepts them).
template <class Checked>
std::string refusal(const Checked& s) {
  try {
    require_supported(s);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(SupportedSpeedComponent, ZeroAndTheRangeFromTenToTheMinus100To10ToThe100) {
  const double inf = std::numeric_limits<double>::infinity();
  for (const double v : {0.0, -0.0, 1e-100, -1e-100, 0.5, -3.0, 1e100, -1e100}) EXPECT_TRUE(supported_speed_component(v)) << v;
  for (const double v : {std::nextafter(1e-100, 0.0), -9e-101, 1e-300, 4.9e-324, std::nextafter(1e100, inf), -2e100, inf, -inf,
                         std::numeric_limits<double>::quiet_NaN()}) {
    EXPECT_FALSE(supported_speed_component(v)) << v;
  }
}

TEST(RequireSupported, NamesTheFirstParticleItRefusesAndWhy) {
  EXPECT_EQ(refusal(two_disks({0.5, 0.0}, {0.0, 0.0})), "");
  const std::string tiny = refusal(two_disks({0.5, 0.0}, {0.0, 1e-300}));
  EXPECT_NE(tiny.find("particle 1's velocity"), std::string::npos) << tiny;
  EXPECT_NE(tiny.find("1e-300"), std::string::npos) << tiny;
  EXPECT_NE(refusal(two_disks({std::numeric_limits<double>::quiet_NaN(), 0.0}, {0, 0})).find("particle 0's velocity"),
            std::string::npos);
  ParticleState s = two_disks({0.5, 0.0}, {0.0, 0.0});
  s.position[1].y() = std::numeric_limits<double>::infinity();
  EXPECT_NE(refusal(s).find("particle 1's position is not finite"), std::string::npos);
  s = two_disks({0.5, 0.0}, {0.0, 0.0});
  s.box_size = 0.0;
  EXPECT_NE(refusal(s).find("box size"), std::string::npos);
  s.box_size = std::numeric_limits<double>::quiet_NaN();
  EXPECT_NE(refusal(s).find("box size"), std::string::npos);
  s = two_disks({0.5, 0.0}, {0.0, 0.0});
  s.velocity.pop_back();
  EXPECT_NE(refusal(s).find("differ in number"), std::string::npos);
  // A box below a disk's diameter holds one particle at most (two hung in their images).
  s = two_disks({0.5, 0.0}, {0.0, 0.0});
  s.box_size = 0.9;
  s.position = {{0.1, 0.1}, {0.5, 0.5}};
  EXPECT_NE(refusal(s).find("smaller than a disk"), std::string::npos);
  s.position.pop_back();
  s.velocity.pop_back();
  EXPECT_EQ(refusal(s), "");
}

// Options that sized no work sensibly: a sampling that never advanced (the time series grew
// without end), near lists over whole clusters, a NaN among the snapshot times (sorted).
TEST(RequireSupported, OptionsThatWouldHangOrExplodeAreRefused) {
  EXPECT_EQ(refusal(SimulationOptions{}), "");
  const double nan = std::numeric_limits<double>::quiet_NaN();
  SimulationOptions o;
  for (const double t : {0.0, -1.0, nan, std::numeric_limits<double>::infinity()}) {
    o = {};
    o.first_sample_time = t;
    EXPECT_NE(refusal(o).find("first_sample_time"), std::string::npos) << t;
  }
  for (const int k : {0, -3, kMaxSamplesPerDecade + 1}) {
    o = {};
    o.samples_per_decade = k;
    EXPECT_NE(refusal(o).find("samples_per_decade"), std::string::npos) << k;
  }
  o = {};
  o.samples_per_decade = kMaxSamplesPerDecade;
  EXPECT_EQ(refusal(o), "");
  for (const double skin : {-1.0, nan, 1e3}) {
    o = {};
    o.near_list_skin = skin;
    EXPECT_NE(refusal(o).find("near_list_skin"), std::string::npos) << skin;
  }
  o = {};
  o.snapshot_times = {1.0, nan};
  EXPECT_NE(refusal(o).find("NaN"), std::string::npos);
  o = {};
  o.samples_per_decade = -3;
  EXPECT_THROW(Simulation(two_disks({0.5, 0.0}, {0.0, 0.0}), CollisionRule::sticking, o), std::invalid_argument);
  ParticleState gas = make_lattice(400, box_size_for(400, 0.01), Lattice::square);
  assign_random_velocities(gas, 1);
  EXPECT_THROW(ElasticGas(gas, o), std::invalid_argument);
}

TEST(RequireSupported, SmallerMistakesSayWhatIsWrong) {
  Simulation sim(two_disks({0.5, 0.0}, {0.0, 0.0}), CollisionRule::sticking);
  EXPECT_EQ(sim.cluster_size(1), 1u);
  try {
    sim.cluster_size(1000);
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(), "no such cluster");
  }
  ParticleState empty;
  empty.box_size = 10.0;
  try {
    ElasticGas gas(empty);
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("elastic gas needs at least one particle"), std::string::npos) << e.what();
  }
}

// The engines refuse at construction (before, Simulation spun forever in aggregate()).
TEST(RequireSupported, SimulationAndElasticGasRefuseATinySpeed) {
  EXPECT_THROW(Simulation(two_disks({1e-300, 0.0}, {0.0, 0.0}), CollisionRule::sticking), std::invalid_argument);
  EXPECT_THROW(Simulation(two_disks({1e-300, 0.0}, {-1e-300, 0.0}), CollisionRule::elastic), std::invalid_argument);
  ParticleState gas = make_lattice(400, box_size_for(400, 0.01), Lattice::square);
  assign_random_velocities(gas, 1);
  gas.velocity[17] = {0.0, 1e-310};
  EXPECT_THROW(ElasticGas{gas}, std::invalid_argument);
  gas.velocity[17] = {0.0, 1e-100};
  ElasticGas ok(gas);
  EXPECT_EQ(ok.particle_count(), 400u);
  // The smallest supported speeds run to their contact.
  Simulation slow(two_disks({1e-100, 0.0}, {0.0, 0.0}), CollisionRule::sticking);
  EXPECT_EQ(slow.aggregate(), StopReason::done);
  EXPECT_NEAR(slow.time() * 1e-100, 3.0, 1e-9);
}

}  // namespace
}  // namespace fractal
