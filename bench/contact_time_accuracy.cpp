// Accuracy and cost of the disk contact-time solver: the textbook quadratic root
// t = (-b - sqrt(b² - ac)) / a against the engine's fractal::contact_time (DESIGN.md §4), both
// in double, each measured against a 113-bit (__float128) evaluation of the same double inputs.
// Sweeps distance 1.01 ... 10^4 and impact parameter from head-on to grazing (1 - b = 1 ... 1e-14);
// writes one CSV row per sample, and the cost per call of each formula to a second CSV.
//
//   contact_time_accuracy ACCURACY_CSV COST_CSV
//
// The impact parameter of a generic orientation cannot be represented closer than about
// distance·2^-53 to the grazing limit (the inputs are doubles), so each row reports the exact
// 1 - b of its rounded inputs next to the nominal one; one orientation in eight is axis-aligned,
// where it is exact.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "fractal/contact_time.hpp"

namespace {

using fractal::kNever;
using fractal::Vec2;

// The naive form: same early exits as the engine's, the textbook discriminant and root.
inline double contact_time_naive(const Vec2& r, const Vec2& u) {
  const double b = r.dot(u);
  if (b >= 0.0) return kNever;
  const double c = r.dot(r) - 1.0;
  if (c <= 0.0) return 0.0;
  const double a = u.dot(u);
  const double discriminant = b * b - a * c;
  if (discriminant < 0.0) return kNever;
  return (-b - std::sqrt(discriminant)) / a;
}

#if defined(__SIZEOF_FLOAT128__)
using Wide = __float128;
constexpr const char* kWideName = "__float128 (113-bit significand)";
// sqrt without libquadmath: a long-double start and two Newton steps give full precision.
Wide wide_sqrt(Wide x) {
  if (x <= 0) return 0;
  Wide y = std::sqrt(static_cast<long double>(x));
  y = (y + x / y) / 2;
  y = (y + x / y) / 2;
  return y;
}
#else
using Wide = long double;
constexpr const char* kWideName = "long double";
Wide wide_sqrt(Wide x) { return x <= 0 ? 0 : std::sqrt(x); }
#endif

// Reference contact time of the exact double inputs. Products of doubles are exact in 113 bits;
// the discriminant uses Lagrange's identity so the grazing cancellation costs no precision that
// matters (about 1e-34 / (1 - b) relative). Returns a negative value for no contact.
Wide contact_time_reference(const Vec2& r, const Vec2& u) {
  const Wide rx = r.x(), ry = r.y(), ux = u.x(), uy = u.y();
  const Wide b = rx * ux + ry * uy;
  if (b >= 0) return -1;
  const Wide c = rx * rx + ry * ry - 1;
  const Wide cross = rx * uy - ry * ux;
  const Wide discriminant = (ux * ux + uy * uy) - cross * cross;
  if (discriminant < 0) return -1;
  return c / (-b + wide_sqrt(discriminant));
}

// 1 - (impact parameter) of the exact double inputs.
Wide gap_reference(const Vec2& r, const Vec2& u) {
  const Wide rx = r.x(), ry = r.y(), ux = u.x(), uy = u.y();
  const Wide cross = rx * uy - ry * ux;
  const Wide cross_abs = cross < 0 ? -cross : cross;
  return 1 - cross_abs / wide_sqrt(ux * ux + uy * uy);
}

double relative_error(double t, Wide reference) {
  if (!(t < kNever)) return std::numeric_limits<double>::infinity();  // missed contact
  const Wide d = static_cast<Wide>(t) - reference;
  return static_cast<double>((d < 0 ? -d : d) / reference);
}

// Disks at distance D with impact parameter b, relative velocity of speed s along angle phi.
void pair_at(double distance, double impact, double phi, double speed, Vec2& r, Vec2& u) {
  const long double c = std::cos(static_cast<long double>(phi)), s = std::sin(static_cast<long double>(phi));
  const long double along = std::sqrt(static_cast<long double>(distance) * distance -
                                      static_cast<long double>(impact) * impact);
  // r = -along * (c, s) + impact * (-s, c), u = speed * (c, s).
  r = Vec2(static_cast<double>(-along * c - impact * s), static_cast<double>(-along * s + impact * c));
  u = Vec2(static_cast<double>(speed * c), static_cast<double>(speed * s));
  if (phi == 0.0) {  // axis-aligned: exact impact parameter
    r = Vec2(static_cast<double>(-along), impact);
    u = Vec2(speed, 0.0);
  }
}

struct Sample {
  Vec2 r, u;
};

// Nanoseconds per call of each of two solvers over a batch: the best of many short repetitions,
// the two interleaved so that a machine shared with other work slows both alike.
struct Cost {
  double naive = std::numeric_limits<double>::infinity();
  double stable = std::numeric_limits<double>::infinity();
};

template <class F>
double time_batch(const std::vector<Sample>& batch, F&& f, double& sink) {
  using clock = std::chrono::steady_clock;
  std::size_t calls = 0;
  double sum = 0.0, elapsed = 0.0;
  const auto start = clock::now();
  do {
    for (const Sample& p : batch) {
      const double t = f(p.r, p.u);
      sum += t < kNever ? t : 1.0;
    }
    calls += batch.size();
    elapsed = std::chrono::duration<double>(clock::now() - start).count();
  } while (elapsed < 0.01);
  sink += sum;
  return elapsed * 1e9 / static_cast<double>(calls);
}

Cost nanoseconds_per_call(const std::vector<Sample>& batch, double& sink) {
  Cost cost;
  for (int rep = 0; rep < 25; ++rep) {
    cost.naive = std::min(cost.naive, time_batch(batch, contact_time_naive, sink));
    cost.stable = std::min(cost.stable, time_batch(batch, fractal::contact_time, sink));
  }
  return cost;
}

bool write_file(const std::string& path, const std::string& text) {
  const std::string tmp = path + ".tmp";
  {
    std::ofstream f(tmp, std::ios::binary);
    if (!f || !(f << text) || !f.flush()) return false;
  }
  return std::rename(tmp.c_str(), path.c_str()) == 0;
}

std::string format(const char* fmt, auto... args) {
  char buffer[512];
  std::snprintf(buffer, sizeof buffer, fmt, args...);
  return buffer;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: contact_time_accuracy ACCURACY_CSV COST_CSV\n");
    return 2;
  }
  const std::vector<double> distances = {1.01, 1.1, 2.0, 10.0, 100.0, 1000.0, 10000.0};
  constexpr int kGapsPerDecade = 4, kDecades = 14, kOrientations = 8;
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> unit(0.0, 1.0);

  std::string csv =
      "distance,impact_parameter,one_minus_b,one_minus_b_nominal,angle,speed,t_reference,t_naive,t_stable,"
      "relative_error_naive,relative_error_stable\n";
  std::size_t rows = 0, skipped = 0, naive_missed = 0, stable_missed = 0;
  double naive_worst = 0.0, stable_worst = 0.0;
  for (double distance : distances) {
    for (int k = 0; k <= kGapsPerDecade * kDecades; ++k) {
      const double nominal = std::pow(10.0, -static_cast<double>(k) / kGapsPerDecade);
      for (int o = 0; o < kOrientations; ++o) {
        const double phi = o == 0 ? 0.0 : 2.0 * std::numbers::pi * unit(rng);
        const double speed = std::pow(10.0, -1.0 + 1.3 * unit(rng));  // 0.1 ... 2
        Vec2 r, u;
        pair_at(distance, 1.0 - nominal, phi, speed, r, u);
        const Wide reference = contact_time_reference(r, u);
        if (reference < 0) {  // the rounded inputs miss: no contact to compare with
          ++skipped;
          continue;
        }
        const double t_naive = contact_time_naive(r, u);
        const double t_stable = fractal::contact_time(r, u);
        const double e_naive = relative_error(t_naive, reference);
        const double e_stable = relative_error(t_stable, reference);
        naive_missed += std::isinf(e_naive);
        stable_missed += std::isinf(e_stable);
        if (std::isfinite(e_naive)) naive_worst = std::max(naive_worst, e_naive);
        if (std::isfinite(e_stable)) stable_worst = std::max(stable_worst, e_stable);
        const double gap = static_cast<double>(gap_reference(r, u));
        csv += format("%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g\n", distance, 1.0 - gap,
                      gap, nominal, phi, speed, static_cast<double>(reference), t_naive, t_stable, e_naive, e_stable);
        ++rows;
      }
    }
  }
  if (!write_file(argv[1], csv)) {
    std::fprintf(stderr, "contact_time_accuracy: cannot write %s\n", argv[1]);
    return 2;
  }

  // Cost: random inputs as in engine_bench (about half receding or missing), and inputs that
  // all make contact (the accuracy sweep's geometry, random distance and impact parameter).
  constexpr std::size_t kBatch = 1 << 14;
  std::vector<Sample> random_batch(kBatch), contact_batch(kBatch);
  std::uniform_real_distribution<double> box(-3.0, 3.0);
  for (Sample& p : random_batch) {
    p.r = Vec2(box(rng), box(rng));
    p.u = Vec2(box(rng), box(rng));
  }
  for (Sample& p : contact_batch) {
    const double distance = std::pow(10.0, 0.005 + 3.995 * unit(rng));
    pair_at(distance, unit(rng) * 0.999, 2.0 * std::numbers::pi * unit(rng), 0.1 + unit(rng), p.r, p.u);
  }
  double sink = 0.0;
  std::string cost = "formula,inputs,ns_per_call\n";
  for (const auto& [name, batch] : {std::pair{"random", &random_batch}, std::pair{"contacting", &contact_batch}}) {
    const auto [naive, stable] = nanoseconds_per_call(*batch, sink);
    cost += format("naive,%s,%.4g\nstable,%s,%.4g\n", name, naive, name, stable);
    std::printf("cost, %s inputs: naive %.3g ns/call, stable %.3g ns/call\n", name, naive, stable);
  }
  if (!write_file(argv[2], cost)) {
    std::fprintf(stderr, "contact_time_accuracy: cannot write %s\n", argv[2]);
    return 2;
  }
  std::printf("reference: %s\n", kWideName);
  std::printf("%zu samples (%zu whose rounded inputs miss left out); worst relative error: naive %.3g "
              "(%zu contacts missed), stable %.3g (%zu missed)\n",
              rows, skipped, naive_worst, naive_missed, stable_worst, stable_missed);
  std::printf("(checksum %g)\n", sink);
  return 0;
}
