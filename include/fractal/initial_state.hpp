// Where a run starts: particles on a square or hexagonal lattice with seeded random
// velocities (DESIGN.md §1), or read from a CSV file. Invariant: no two particles overlap.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

#include "fractal/particle_state.hpp"

namespace fractal {

// An error the user caused (bad parameter or input file); the message is one line.
struct InputError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// `text` with its control bytes escaped (\xNN), so that a message holding it (a path with a
// newline in it) stays one line.
std::string escape_control_bytes(std::string_view text);

// A number's text without one leading '+' (as in "+0.1", which std::from_chars refuses);
// "+-1", "++1" and "+" are left as they are, for from_chars to refuse.
std::string_view without_plus_sign(std::string_view text);

enum class Lattice : std::uint8_t { square, hexagonal };

const char* to_string(Lattice lattice);
inline constexpr double kSquareLatticeLimit = 0.78539816339744830962;     // pi / 4
inline constexpr double kHexagonalLatticeLimit = 0.90689968211710892529;  // pi / (2 sqrt 3)

// Box side for N particles at packing fraction nu.
double box_size_for(std::size_t particles, double packing_fraction);

// N particles on the lattice filling a box of side L, in row-major order. Throws InputError
// when the lattice cannot hold them without overlap (naming the lattice that could).
ParticleState make_lattice(std::size_t particles, double box_size, Lattice lattice);

// Velocity components i.i.d. uniform in [-1/2, 1/2) from a stream defined by the seed
// alone (mt19937_64, 53-bit mantissa conversion), centre-of-mass velocity removed.
void assign_random_velocities(ParticleState& state, std::uint64_t seed);

// Reads `x,y,vx,vy` rows (header required, columns in any order, extra columns ignored).
// Row k is particle k, unless the header has an `id` column (as initial.csv has) that lists
// 0 ... N - 1 once each, in any order: then particle k is the row with id k. Any other id
// column (1-based, labels) is ignored, and *warning (when given) says why.
// Positions outside [0, L) are wrapped into the periodic box, and *warning counts them. A
// UTF-8 byte order mark and a '+' before a number are accepted. Throws InputError naming the
// file and line for a missing column, a non-numeric, NaN or infinite value, a speed component
// above 1e100 or (other than 0) below 1e-100, or overlapping particles. (Several warnings
// share the one line, joined by "; ".)
ParticleState read_initial_csv(const std::string& path, double box_size, std::string* warning = nullptr);

}  // namespace fractal
