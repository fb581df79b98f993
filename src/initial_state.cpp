// Lattice starts, seeded velocities and the CSV reader for --initial.
#include "fractal/initial_state.hpp"

#include <charconv>
#include <cstdio>
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <vector>

#include "fractal/overlap.hpp"

namespace fractal {

const char* to_string(Lattice lattice) {
  return lattice == Lattice::square ? "square" : "hexagonal";
}

double box_size_for(std::size_t particles, double packing_fraction) {
  return std::sqrt(static_cast<double>(particles) * 3.14159265358979323846 / (4.0 * packing_fraction));
}

namespace {

struct Layout {
  std::size_t columns = 1, rows = 1;
  double nearest = 0.0;  // nearest-neighbour distance
};

Layout square_layout(std::size_t n, double box) {
  Layout l;
  l.columns = static_cast<std::size_t>(std::ceil(std::sqrt(static_cast<double>(n))));
  while (l.columns * l.columns < n) ++l.columns;  // guard against sqrt rounding
  l.rows = (n + l.columns - 1) / l.columns;
  l.nearest = std::min(box / static_cast<double>(l.columns), box / static_cast<double>(l.rows));
  return l;
}

// Even row counts keep the half-spacing shift of alternate rows periodic.
Layout hexagonal_layout(std::size_t n, double box) {
  Layout best;
  const auto max_rows = static_cast<std::size_t>(2.0 * std::sqrt(static_cast<double>(n))) + 2;
  for (std::size_t rows = 2; rows <= max_rows; rows += 2) {
    const std::size_t columns = (n + rows - 1) / rows;
    const double ax = box / static_cast<double>(columns);
    const double ay = box / static_cast<double>(rows);
    const double nearest = std::min({ax, std::hypot(0.5 * ax, ay), 2.0 * ay});
    if (nearest > best.nearest) best = {columns, rows, nearest};
  }
  return best;
}

std::string format_number(double v) {
  std::ostringstream s;
  s.precision(6);
  s << v;
  return s.str();
}

}  // namespace

ParticleState make_lattice(std::size_t n, double box, Lattice lattice) {
  if (n == 0) throw InputError("the number of particles must be at least 1");
  if (!(box > 0.0) || !std::isfinite(box)) throw InputError("the box size must be positive and finite");
  const Layout layout = lattice == Lattice::square ? square_layout(n, box) : hexagonal_layout(n, box);
  if (n > 1 && layout.nearest < 1.0) {
    const double nu = packing_fraction(n, box);
    const std::string limit = lattice == Lattice::square
                                  ? "; the square lattice holds up to pi/4 = 0.7854 at best, less where N is not a "
                                    "square number (ceil(sqrt N) columns)"
                                  : "; a hexagonal lattice holds up to pi/(2 sqrt 3) = 0.9069 at best, less where its "
                                    "rows do not fit the square box evenly";
    const std::string hint = lattice == Lattice::square && nu <= kHexagonalLatticeLimit
                                 ? ", a hexagonal one up to pi/(2 sqrt 3) = 0.9069: use --lattice hexagonal"
                                 : ": lower the packing fraction (or enlarge the box)";
    throw InputError(std::string("a ") + to_string(lattice) + " lattice cannot hold " + std::to_string(n) +
                     " particles at packing fraction " + format_number(nu) + " without overlap (spacing " +
                     format_number(layout.nearest) + " < 1)" + limit + hint);
  }
  ParticleState s;
  s.box_size = box;
  s.position.resize(n);
  s.velocity.assign(n, Vec2::Zero());
  const double ax = box / static_cast<double>(layout.columns);
  const double ay = box / static_cast<double>(layout.rows);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t column = i % layout.columns, row = i / layout.columns;
    // Hexagonal rows alternate between a quarter and three quarters of a spacing.
    const double shift = lattice == Lattice::square ? 0.5 : (row % 2 == 0 ? 0.25 : 0.75);
    s.position[i] = wrap(Vec2((static_cast<double>(column) + shift) * ax,
                              (static_cast<double>(row) + 0.5) * ay),
                         box);
  }
  return s;
}

void assign_random_velocities(ParticleState& state, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  auto uniform = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53 - 0.5; };
  Vec2 sum = Vec2::Zero();
  for (Vec2& v : state.velocity) {
    const double vx = uniform();
    const double vy = uniform();
    v = Vec2(vx, vy);
    sum += v;
  }
  if (state.velocity.empty()) return;
  const Vec2 mean = sum / static_cast<double>(state.velocity.size());
  for (Vec2& v : state.velocity) v -= mean;
}

std::string escape_control_bytes(std::string_view text) {
  std::string out;
  for (const unsigned char c : text) {
    if (c < 0x20 || c == 0x7f) {
      char escaped[5];
      std::snprintf(escaped, sizeof escaped, "\\x%02x", c);
      out += escaped;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

std::string_view without_plus_sign(std::string_view text) {
  return text.size() > 1 && text[0] == '+' && text[1] != '+' && text[1] != '-' ? text.substr(1) : text;
}

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

constexpr double kMaxCoordinate = 1e9;

// A field as it may appear in a one-line message: control bytes escaped, at most 40 bytes.
std::string printable(std::string_view text) {
  const std::string out = escape_control_bytes(text.substr(0, 40));
  return text.size() > 40 ? out + "..." : out;
}

std::vector<std::string_view> split(std::string_view line) {
  std::vector<std::string_view> fields;
  std::size_t start = 0;
  while (true) {
    const std::size_t comma = line.find(',', start);
    fields.push_back(trim(line.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start)));
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return fields;
}

// Rows to particles by an id column: where the ids are 0 ... N - 1, each once, in any order,
// particle k is the row with id k (line_of follows, for the overlap message) and "" is
// returned; otherwise the rows stay in file order and the first id that is not is described.
std::string place_by_id(const std::vector<std::string>& ids, std::vector<std::size_t>& line_of, ParticleState& s) {
  const std::size_t n = s.size();
  std::vector<std::size_t> row_of(n, n);
  for (std::size_t r = 0; r < n; ++r) {
    const std::string_view text = ids[r];
    std::uint64_t id = 0;
    const char* end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), end, id);
    const std::string where = "line " + std::to_string(line_of[r]) + ": id '" + printable(text) + "'";
    if (ec != std::errc() || ptr != end || text.empty()) return where + " is not a whole number";
    if (id >= n) return where + " is beyond N - 1 = " + std::to_string(n - 1);
    if (row_of[id] != n) return where + " again (first on line " + std::to_string(line_of[row_of[id]]) + ")";
    row_of[id] = r;
  }
  ParticleState placed;
  placed.box_size = s.box_size;
  placed.position.resize(n);
  placed.velocity.resize(n);
  std::vector<std::size_t> placed_lines(n);
  for (std::size_t k = 0; k < n; ++k) {  // every id once among n rows: row_of is a permutation
    placed.position[k] = s.position[row_of[k]];
    placed.velocity[k] = s.velocity[row_of[k]];
    placed_lines[k] = line_of[row_of[k]];
  }
  s = std::move(placed);
  line_of = std::move(placed_lines);
  return "";
}

}  // namespace

ParticleState read_initial_csv(const std::string& path, double box, std::string* warning) {
  if (!(box > 0.0) || !std::isfinite(box)) throw InputError(path + ": --box-size must be positive and finite");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open for reading");
  std::string line;
  std::size_t line_number = 0;
  const char* names[4] = {"x", "y", "vx", "vy"};
  long column[4] = {-1, -1, -1, -1};
  long id_column = -1;  // optional: each row's particle id (as fractal-ed writes initial.csv)
  std::size_t header_width = 0;
  while (std::getline(in, line)) {
    ++line_number;
    if (line_number == 1 && line.starts_with("\xEF\xBB\xBF")) line.erase(0, 3);  // a UTF-8 byte order mark
    if (!trim(line).empty()) break;
  }
  if (trim(line).empty()) throw InputError(path + ": empty file (expected a header x,y,vx,vy)");
  {
    const auto fields = split(line);
    header_width = fields.size();
    for (std::size_t f = 0; f < fields.size(); ++f) {
      if (fields[f] == "id") {
        if (id_column >= 0)
          throw InputError(path + ":" + std::to_string(line_number) + ": header names column 'id' twice");
        id_column = static_cast<long>(f);
      }
      for (int k = 0; k < 4; ++k) {
        if (fields[f] != names[k]) continue;
        if (column[k] >= 0)
          throw InputError(path + ":" + std::to_string(line_number) + ": header names column '" + names[k] + "' twice");
        column[k] = static_cast<long>(f);
      }
    }
    for (int k = 0; k < 4; ++k) {
      if (column[k] < 0)
        throw InputError(path + ":" + std::to_string(line_number) + ": header lacks column '" + names[k] +
                         "' (expected x,y,vx,vy)");
    }
  }
  ParticleState s;
  s.box_size = box;
  std::vector<std::size_t> line_of;
  std::vector<std::string> ids;  // the id column's texts, read once all rows are in
  std::size_t wrapped = 0, first_wrapped_line = 0;  // positions outside [0, L), wrapped into the box
  while (std::getline(in, line)) {
    ++line_number;
    if (trim(line).empty()) continue;
    const auto fields = split(line);
    if (fields.size() != header_width)
      throw InputError(path + ":" + std::to_string(line_number) + ": expected " + std::to_string(header_width) +
                       " fields, found " + std::to_string(fields.size()));
    double value[4];
    for (int k = 0; k < 4; ++k) {
      const std::string_view text = fields[static_cast<std::size_t>(column[k])];
      const char* end = text.data() + text.size();
      const auto [ptr, ec] = std::from_chars(without_plus_sign(text).data(), end, value[k]);
      if (ec != std::errc() || ptr != end || text.empty())
        throw InputError(path + ":" + std::to_string(line_number) + ": column '" + names[k] + "': '" + printable(text) +
                         (ec == std::errc::result_out_of_range ? "' is out of range" : "' is not a number"));
      if (!std::isfinite(value[k]))
        throw InputError(path + ":" + std::to_string(line_number) + ": column '" + names[k] + "' is not finite");
    }
    // The engine's rule (supported_speed_component()), its two reasons told apart.
    if (!supported_speed_component(value[2]) || !supported_speed_component(value[3])) {
      if (std::abs(value[2]) > kMaxSpeedComponent || std::abs(value[3]) > kMaxSpeedComponent)
        throw InputError(path + ":" + std::to_string(line_number) + ": speed component above " +
                         format_number(kMaxSpeedComponent));
      for (const double v : {value[2], value[3]}) {
        if (!supported_speed_component(v))
          throw InputError(path + ":" + std::to_string(line_number) + ": speed component " + format_number(v) +
                           " below " + format_number(kMinSpeedComponent) + " (other than 0)");
      }
    }
    // Beyond this, positions lose every digit below the box.
    if (std::abs(value[0]) > kMaxCoordinate * box || std::abs(value[1]) > kMaxCoordinate * box)
      throw InputError(path + ":" + std::to_string(line_number) + ": position more than " +
                       format_number(kMaxCoordinate) + " box sizes from the origin");
    if (id_column >= 0) ids.emplace_back(fields[static_cast<std::size_t>(id_column)]);
    const Vec2 position(value[0], value[1]);
    s.position.push_back(wrap(position, box));
    if (!(position.x() >= 0.0 && position.x() < box && position.y() >= 0.0 && position.y() < box) && wrapped++ == 0)
      first_wrapped_line = line_number;
    s.velocity.emplace_back(value[2], value[3]);
    line_of.push_back(line_number);
  }
  if (in.bad()) throw InputError(path + ": read error");
  if (s.size() == 0) throw InputError(path + ": no particles (only a header)");
  std::string warnings;
  if (wrapped > 0) {
    warnings = path + ": " + std::to_string(wrapped) + " position" + (wrapped == 1 ? "" : "s") +
               " outside [0, L) wrapped into the periodic box (the first on line " + std::to_string(first_wrapped_line) +
               ")";
  }
  if (id_column >= 0) {
    if (const std::string problem = place_by_id(ids, line_of, s); !problem.empty()) {
      warnings += (warnings.empty() ? "" : "; ") + path + ": its id column does not list 0 ... N - 1 once each (" +
                  problem + "), so it is ignored and row k is particle k";
    }
  }
  if (warning != nullptr) *warning = warnings;
  if (const auto overlap = find_overlap(s)) {
    throw InputError(path + ":" + std::to_string(line_of[overlap->j]) + ": particle " + std::to_string(overlap->j) +
                     " overlaps particle " + std::to_string(overlap->i) + " (line " +
                     std::to_string(line_of[overlap->i]) + ") at distance " + format_number(overlap->distance));
  }
  return s;
}

}  // namespace fractal
