// Microbenchmarks of the engine's kernels, each through the library's own code: the contact
// time (random inputs, most of them receding, and contacts only), the gas's candidate
// filter, the narrow phase between clusters of S particles, the aggregation's event queue
// and the gas's calendar at 10^6 events, a broad-phase refresh, the re-prediction of a
// merged cluster, and whole small aggregations and elastic phases.
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <bit>
#include <cmath>
#include <random>

#include "fractal/broad_phase.hpp"
#include "fractal/contact_filter.hpp"
#include "fractal/contact_time.hpp"
#include "fractal/elastic_gas.hpp"
#include "fractal/event_queue.hpp"
#include "fractal/initial_state.hpp"
#include "fractal/narrow_phase.hpp"
#include "fractal/particle_event_calendar.hpp"
#include "fractal/simulation.hpp"

namespace fractal {
namespace {

// contact_time() over 1024 (separation, relative velocity) pairs, round and round.
void time_contact_times(benchmark::State& state, const std::vector<Vec2>& r, const std::vector<Vec2>& v) {
  std::size_t i = 0;
  for (auto _ : state) {
    benchmark::DoNotOptimize(contact_time(r[i & 1023], v[i & 1023]));
    ++i;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}

void BM_ContactTime(benchmark::State& state) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-3, 3);
  std::vector<Vec2> r(1024), v(1024);
  for (int i = 0; i < 1024; ++i) {
    r[i] = {u(rng), u(rng)};
    v[i] = {u(rng), u(rng)};
  }
  time_contact_times(state, r, v);
}
BENCHMARK(BM_ContactTime);

// The same kernel on contacts only (approaching pairs that touch, at distances 1 to 4): the
// square root and the division every time. Of BM_ContactTime's random inputs about 1 in 8
// gets that far; the rest leave at the receding or the missing test.
void BM_ContactTimeHit(benchmark::State& state) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-3, 3);
  std::vector<Vec2> r, v;
  while (r.size() < 1024) {
    const Vec2 ri(u(rng), u(rng)), vi(u(rng), u(rng));
    const double t = contact_time(ri, vi);
    if (ri.norm() > 1.0 && std::isfinite(t) && t > 0.0) {
      r.push_back(ri);
      v.push_back(vi);
    }
  }
  time_contact_times(state, r, v);
}
BENCHMARK(BM_ContactTimeHit);

// The gas's candidate filter (which of a cell's candidates can touch at all): pairs of the
// same random relative paths as BM_ContactTime, two lanes (SSE2) or, where the CPU runs AVX,
// four at a time, or, where it runs AVX-512, eight. Items: candidates tested.
void BM_ContactFilter(benchmark::State& state) {
  const auto lanes = static_cast<std::size_t>(state.range(0));
  if ((lanes == 4 && !four_lanes_available()) || (lanes == 8 && !eight_lanes_available())) {
    state.SkipWithError(lanes == 4 ? "no four lanes here (built on x86-64 only, run where the CPU has AVX)"
                                   : "no eight lanes here (built on x86-64 only, run where the CPU has AVX-512)");
    return;
  }
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-3, 3);
  std::vector<double> rx(1024), ry(1024), ux(1024), uy(1024);
  for (int i = 0; i < 1024; ++i) {
    rx[i] = u(rng);
    ry[i] = u(rng);
    ux[i] = u(rng);
    uy[i] = u(rng);
  }
  std::size_t i = 0;
  unsigned bits = 0;
  for (auto _ : state) {
    const std::size_t k = i & 1023;
#if defined(FRACTAL_FOUR_LANES)
    if (lanes == 8) {
      bits += may_contact8(&rx[k], &ry[k], &ux[k], &uy[k]);
    } else if (lanes == 4) {
      bits += may_contact4(&rx[k], &ry[k], &ux[k], &uy[k]);
    } else
#endif
    {
      bits += may_contact(Lanes2{rx[k], rx[k + 1]}, Lanes2{ry[k], ry[k + 1]}, Lanes2{ux[k], ux[k + 1]}, Lanes2{uy[k], uy[k + 1]});
    }
    benchmark::DoNotOptimize(bits);
    i += lanes;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * lanes));
}
BENCHMARK(BM_ContactFilter)->Arg(2)->Arg(4)->Arg(8);

// Two random-walk clusters of S particles each, approaching each other. Their trees grow by
// insertions and are rebuilt whenever the size reaches a power of two from 64 on, as the
// engine rebuilds a cluster's tree when its size passes one (Simulation's merge; here one
// particle joins at a time): at S = 10^5, rebuilt at 65 536, then 34 464 insertions. The
// calls cycle through 64 approach directions, so that they do not all walk one path through
// the same nodes.
void BM_NarrowPhase(benchmark::State& state) {
  const auto s = static_cast<std::size_t>(state.range(0));
  ClusterForest forest(2 * s);
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> angle(0, 6.283185307179586);
  std::uint32_t roots[2];
  double extent = 0.0;
  for (int c = 0; c < 2; ++c) {
    Vec2 p = Vec2::Zero();
    roots[c] = static_cast<std::uint32_t>(c * s);
    for (std::size_t k = 0; k < s; ++k) {
      const double phi = angle(rng);
      if (k > 0) p += Vec2(std::cos(phi), std::sin(phi)) * 1.01;
      const auto id = static_cast<std::uint32_t>(c * s + k);
      forest.set_offset(id, p);
      if (k > 0) roots[c] = forest.merge(roots[c], id, Vec2::Zero());
      if (k + 1 >= 64 && std::has_single_bit(k + 1)) roots[c] = forest.rebuild(roots[c]);
    }
    extent = std::max(extent, forest.node(roots[c]).radius);
  }
  // Cluster 1 at 2.5 extents from cluster 0 in direction phi, moving towards it with a miss
  // of 0.3 extents across (so that the first contact is off the line of centres).
  struct Approach {
    Vec2 offset, velocity;
  };
  std::vector<Approach> approaches;
  for (int k = 0; k < 64; ++k) {
    const double phi = 6.283185307179586 * k / 64.0;
    const Vec2 along(std::cos(phi), std::sin(phi)), across(-std::sin(phi), std::cos(phi));
    approaches.push_back({(2.5 * along + 0.3 * across) * extent, -along});
  }
  NarrowPhaseScratch scratch;
  std::size_t k = 0;
  for (auto _ : state) {
    const Approach& a = approaches[k++ & 63];
    benchmark::DoNotOptimize(first_contact(forest, roots[0], roots[1], a.offset, a.velocity, 10 * extent, 1e9, scratch));
  }
  state.counters["node_pairs_per_call"] =
      static_cast<double>(scratch.node_pairs) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_NarrowPhase)->RangeMultiplier(10)->Range(10, 100000);

void BM_EventQueuePushPop(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  EventQueue q;
  q.reserve(n);
  double now = 0.0;
  for (std::size_t i = 0; i < n; ++i) q.push({u(rng), 1, 2, 0, 0, 0, 0, 0, 0, EventKind::contact});
  for (auto _ : state) {  // hold model: pop the earliest, push one later event
    const Event e = q.pop();
    now = e.time;
    q.push({now + u(rng), 1, 2, 0, 0, 0, 0, 0, 0, EventKind::contact});
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_EventQueuePushPop)->Arg(1000000);

void BM_Aggregate(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  ParticleState start = make_lattice(n, box_size_for(n, 0.0078), Lattice::square);
  assign_random_velocities(start, 1);
  for (auto _ : state) {
    Simulation sim(start, CollisionRule::sticking);
    sim.aggregate();
    benchmark::DoNotOptimize(sim.cluster_count());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations() * n));
}
BENCHMARK(BM_Aggregate)->Arg(10000)->Unit(benchmark::kMillisecond);

// The elastic phase: collisions per second of the hard-disk gas (thermalization to 10
// collisions per particle) at N particles and packing fraction nu/10000, single thread, with
// the candidate filter four lanes wide where the CPU runs AVX (third argument 4) or two (2).
void BM_ElasticGas(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  const double nu = static_cast<double>(state.range(1)) / 10000.0;
  ParticleState start = make_lattice(n, box_size_for(n, nu), Lattice::square);
  assign_random_velocities(start, 1);
  SimulationOptions options;
  options.filter_lanes = static_cast<std::uint32_t>(state.range(2));
  std::uint64_t collisions = 0, events = 0;
  for (auto _ : state) {
    ElasticGas gas(start, options);
    state.counters["filter_lanes"] = gas.filter_lanes();
    gas.thermalize(10);
    collisions += gas.counters().elastic_collisions;
    events += gas.counters().events;
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(collisions));
  state.counters["events_per_collision"] = static_cast<double>(events) / static_cast<double>(collisions);
}
BENCHMARK(BM_ElasticGas)->Args({10000, 78, 8})->Args({10000, 78, 4})->Args({10000, 78, 2})->Args({10000, 3000, 4})
    ->Args({10000, 3000, 2})->Args({100000, 78, 8})->Args({100000, 78, 4})->Args({100000, 78, 2})->Args({100000, 3000, 4})
    ->Args({100000, 3000, 2})
    ->Unit(benchmark::kMillisecond)->Iterations(1);

// The broad phase's part of a window refresh: one cluster's swept box removed, re-inserted
// a window further on, and the clusters sharing its cells queried (not the rest of a refresh
// event: the narrow phase against those candidates, the push of its events), in a grid of N
// single particles at random places, sized as the engine sizes a dilute scene (mean spacing
// 10 d, as at nu = 0.0078: cells of 1.3 spacings, a window of 1.5 cells; Simulation's
// kDiluteSizing).
void BM_BroadPhaseRefresh(benchmark::State& state) {
  const auto n = static_cast<std::uint32_t>(state.range(0));
  const double spacing = 10.0;
  const double box = std::sqrt(static_cast<double>(n)) * spacing;
  const double cell = 1.3 * spacing;
  const double window = 1.5 * cell;
  BroadPhase grid(box, cell, n);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> where(0.0, box);
  std::vector<Vec2> at(n);
  const auto swept = [&](std::uint32_t c) {
    return Box{Vec2(at[c].x() - 0.5, at[c].y() - 0.5), Vec2(at[c].x() + 0.5 + window, at[c].y() + 0.5)};
  };
  for (std::uint32_t c = 0; c < n; ++c) {
    at[c] = {where(rng), where(rng)};
    const Box b = swept(c);
    grid.insert(c, {&b, 1});
  }
  std::uniform_int_distribution<std::uint32_t> pick(0, n - 1);
  std::vector<std::uint32_t> found;
  std::size_t candidates = 0;
  for (auto _ : state) {
    const std::uint32_t c = pick(rng);
    grid.remove(c);
    at[c].x() = wrap(at[c].x() + window, box);
    const Box b = swept(c);
    grid.insert(c, {&b, 1});
    found.clear();
    grid.query({&b, 1}, found);
    candidates += found.size();
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
  state.counters["candidates_per_refresh"] = static_cast<double>(candidates) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_BroadPhaseRefresh)->Arg(10000)->Arg(1000000);

// The elastic phase's event list: one event per particle updated in place, at 10^6.
void BM_ParticleEventCalendarUpdate(benchmark::State& state) {
  const auto n = static_cast<std::uint32_t>(state.range(0));
  std::mt19937_64 rng(3);
  std::exponential_distribution<double> gap(1.0);
  std::vector<ParticleEvent> entries(n);
  for (std::uint32_t p = 0; p < n; ++p) entries[p] = {gap(rng) * n, p, ParticleEvent::kNoPartner};
  ParticleEventCalendar calendar;
  calendar.assign(entries);
  for (auto _ : state) {
    ParticleEvent e = calendar.top();
    e.time += gap(rng) * n;  // the popped particle's next event, as in the gas
    calendar.update(e);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()));
}
BENCHMARK(BM_ParticleEventCalendarUpdate)->Arg(1000000);

}  // namespace
}  // namespace fractal

namespace fractal {
namespace {

// Re-prediction of a merged cluster of about S particles against its candidates, through
// the engine's own predictor, at 1 and 2 threads: a dense scene aggregated until one cluster
// reaches S, then that cluster re-predicted again and again.
void BM_RepredictMergedCluster(benchmark::State& state) {
  const auto size = static_cast<std::uint32_t>(state.range(0));
  const auto threads = static_cast<std::size_t>(state.range(1));
  const tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads);
  const std::size_t n = std::max<std::size_t>(4 * size, 400);
  ParticleState start = make_lattice(n, box_size_for(n, 0.3), Lattice::square);
  assign_random_velocities(start, 1);
  SimulationOptions options;
  options.stop_at_cluster_size = size;
  Simulation sim(start, CollisionRule::sticking, options);
  sim.aggregate();
  const std::uint32_t cluster = sim.largest_cluster();
  const std::uint64_t pairs_before = sim.counters().candidate_pairs;
  for (auto _ : state) sim.repredict_cluster(cluster);
  state.counters["cluster_size"] = sim.cluster_size(cluster);
  state.counters["candidates"] =
      static_cast<double>(sim.counters().candidate_pairs - pairs_before) / static_cast<double>(state.iterations());
}
BENCHMARK(BM_RepredictMergedCluster)
    ->ArgsProduct({{10, 100, 1000, 10000, 100000}, {1, 2}})
    ->UseRealTime()
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace fractal
