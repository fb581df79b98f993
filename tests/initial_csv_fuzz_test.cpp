// Randomized-corpus fuzz test of read_initial_csv: valid files, then mutations of them,
// then random bytes. Property: the reader either returns a state whose size is the number
// of data rows, with positions in [0, L) and finite values, or throws InputError whose
// message is one line starting with the file path; it never crashes or throws anything
// else. A small reference model of the documented format also says, where it is sure,
// whether a file must be accepted or rejected and on which line the first error lies.
// The stream is mt19937_64 from a fixed seed (FRACTAL_FUZZ_SEED overrides it).
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <optional>
#include <random>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "fractal/initial_state.hpp"
#include "fractal/vec.hpp"

namespace fractal {
namespace {

std::uint64_t base_seed() {
  const char* env = std::getenv("FRACTAL_FUZZ_SEED");
  return env != nullptr && *env != '\0' ? std::strtoull(env, nullptr, 0) : 0x5eed'f4ac'7a1e'd001ULL;
}

// Printable form of an input for failure messages (bytes escaped, long inputs elided).
std::string escaped(std::string_view s, std::size_t limit = 400) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    if (out.size() >= limit) {
      out += "...(" + std::to_string(s.size()) + " bytes)";
      break;
    }
    const auto c = static_cast<unsigned char>(s[i]);
    if (c == '\n') {
      out += "\\n";
    } else if (c == '\r') {
      out += "\\r";
    } else if (c == '\t') {
      out += "\\t";
    } else if (c == '\\') {
      out += "\\\\";
    } else if (c < 0x20 || c >= 0x7f) {
      char buffer[8];
      std::snprintf(buffer, sizeof buffer, "\\x%02x", c);
      out += buffer;
    } else {
      out += static_cast<char>(c);
    }
  }
  return out;
}

std::string format_double(const char* format, double v) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, format, v);
  return buffer;
}

// ---------------------------------------------------------------------------------------
// Reference model of the documented format: lines split on '\n'; fields split on ',' and
// trimmed of spaces and tabs (and trailing '\r'); the first non-blank line is the header,
// which must name x, y, vx, vy; every later non-blank line must have as many fields as the
// header, and the four named fields must be decimal numbers (optional '-', digits with an
// optional point, optional exponent) with a finite value; no two disks may overlap.

enum class Verdict { accept, reject, either };

struct Expectation {
  Verdict verdict = Verdict::either;
  std::size_t rows = 0;                     // non-blank lines after the header
  std::optional<std::size_t> error_line;    // line of the first error, where it is certain
};

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split_fields(std::string_view line) {
  std::vector<std::string_view> fields;
  while (true) {
    const std::size_t comma = line.find(',');
    fields.push_back(trim(line.substr(0, comma)));
    if (comma == std::string_view::npos) return fields;
    line.remove_prefix(comma + 1);
  }
}

bool is_digit(char c) { return c >= '0' && c <= '9'; }

// A decimal number as the format allows it: [+-]?(d+(.d*)?|.d+)([eE][+-]?d+)?
bool decimal_syntax(std::string_view s) {
  std::size_t i = 0;
  if (i < s.size() && (s[i] == '-' || s[i] == '+')) ++i;
  std::size_t digits = 0;
  while (i < s.size() && is_digit(s[i])) ++i, ++digits;
  if (i < s.size() && s[i] == '.') {
    ++i;
    while (i < s.size() && is_digit(s[i])) ++i, ++digits;
  }
  if (digits == 0) return false;
  if (i < s.size() && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    if (i < s.size() && (s[i] == '+' || s[i] == '-')) ++i;
    std::size_t exponent_digits = 0;
    while (i < s.size() && is_digit(s[i])) ++i, ++exponent_digits;
    if (exponent_digits == 0) return false;
  }
  return i == s.size();
}

// accept: a finite number that converts without range trouble; reject: not a number or
// overflow; either: the value under- or overflows near the limits, where whether the
// reader rejects a rounding to 0 or to the largest double is its own choice.
Verdict number_verdict(std::string_view s, double& value) {
  if (!decimal_syntax(s)) return Verdict::reject;
  const std::string text(s);
  errno = 0;
  value = std::strtod(text.c_str(), nullptr);
  if (errno == ERANGE) return std::isinf(value) ? Verdict::reject : Verdict::either;
  return std::isfinite(value) ? Verdict::accept : Verdict::reject;
}

std::vector<std::string_view> split_lines(std::string_view text) {
  std::vector<std::string_view> lines;
  while (!text.empty()) {
    const std::size_t newline = text.find('\n');
    lines.push_back(text.substr(0, newline));
    if (newline == std::string_view::npos) break;
    text.remove_prefix(newline + 1);
  }
  return lines;
}

Expectation expect_of(std::string_view text, double box) {
  Expectation e;
  if (text.starts_with("\xEF\xBB\xBF")) text.remove_prefix(3);  // a UTF-8 byte order mark
  const auto lines = split_lines(text);
  std::size_t h = 0;
  while (h < lines.size() && trim(lines[h]).empty()) ++h;
  if (h == lines.size()) {
    e.verdict = Verdict::reject;
    return e;
  }
  const auto header = split_fields(lines[h]);
  const char* names[4] = {"x", "y", "vx", "vy"};
  std::size_t column[4];
  bool duplicated = false;
  for (int k = 0; k < 4; ++k) {
    std::size_t found = 0;
    for (std::size_t f = 0; f < header.size(); ++f) {
      if (header[f] == names[k]) column[k] = f, ++found;
    }
    if (found == 0) {
      e.verdict = Verdict::reject;
      e.error_line = h + 1;
      return e;
    }
    duplicated = duplicated || found > 1;
  }
  // A required name given twice is an error on the header line.
  if (duplicated) {
    e.verdict = Verdict::reject;
    e.error_line = h + 1;
    return e;
  }
  Verdict verdict = Verdict::accept;
  bool certain_line = true;
  std::vector<Vec2> position;
  for (std::size_t l = h + 1; l < lines.size(); ++l) {
    if (trim(lines[l]).empty()) continue;
    ++e.rows;
    if (verdict == Verdict::reject) continue;
    const auto fields = split_fields(lines[l]);
    if (fields.size() != header.size()) {
      verdict = Verdict::reject;
      if (certain_line) e.error_line = l + 1;
      continue;
    }
    double value[4] = {0, 0, 0, 0};
    for (int k = 0; k < 4 && verdict != Verdict::reject; ++k) {
      const Verdict v = number_verdict(fields[column[k]], value[k]);
      if (v == Verdict::reject) {
        verdict = Verdict::reject;
        if (certain_line) e.error_line = l + 1;
      } else if (v == Verdict::either) {
        // The reader may stop here; a later error's line is then no longer certain.
        certain_line = false;
        if (verdict == Verdict::accept) verdict = Verdict::either;
      }
    }
    // The documented limits: 1e-100 <= |v| <= 1e100 or v = 0 (squared speeds must neither
    // overflow nor underflow) and positions within 1e9 box sizes of the origin (beyond,
    // wrapping loses every digit).
    const auto bad_speed = [](double v) { return std::abs(v) > 1e100 || (v != 0.0 && std::abs(v) < 1e-100); };
    if (verdict != Verdict::reject &&
        (bad_speed(value[2]) || bad_speed(value[3]) || std::abs(value[0]) > 1e9 * box ||
         std::abs(value[1]) > 1e9 * box)) {
      verdict = Verdict::reject;
      if (certain_line) e.error_line = l + 1;
    }
    position.emplace_back(wrap(value[0], box), wrap(value[1], box));
  }
  if (verdict == Verdict::reject) {
    e.verdict = Verdict::reject;
    return e;
  }
  if (e.rows == 0) {
    e.verdict = Verdict::reject;
    return e;
  }
  // Brute-force overlap test; distances within a hair of the tolerance are left open.
  constexpr double kTolerance = 1e-9;
  for (std::size_t i = 0; i < position.size() && verdict != Verdict::reject; ++i) {
    for (std::size_t j = i + 1; j < position.size(); ++j) {
      const double dx = minimum_image(position[j].x() - position[i].x(), box);
      const double dy = minimum_image(position[j].y() - position[i].y(), box);
      const double d = std::sqrt(dx * dx + dy * dy);
      if (d < 1.0 - kTolerance - 1e-12) {
        verdict = Verdict::reject;
        break;
      }
      if (d < 1.0 - kTolerance + 1e-12) verdict = Verdict::either;
    }
  }
  if (verdict == Verdict::reject) e.error_line.reset();  // overlap lines: not predicted here
  e.verdict = verdict;
  return e;
}

// ---------------------------------------------------------------------------------------
// Generators.

class Fuzzer {
 public:
  explicit Fuzzer(std::uint64_t seed) : rng_(seed) {}

  std::uint64_t next() { return rng_(); }
  std::size_t below(std::size_t n) { return n == 0 ? 0 : static_cast<std::size_t>(rng_() % n); }
  bool chance(double p) { return std::uniform_real_distribution<double>(0.0, 1.0)(rng_) < p; }
  double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng_); }
  template <class T>
  const T& pick(const std::vector<T>& v) { return v[below(v.size())]; }

  double box() { return pick(std::vector<double>{3.0, 5.0, 10.0, 37.5, 100.0, 1234.5678, 1e6}); }

  // A number in one of the spellings the format allows, all within 1e-9 of the value.
  std::string spell(double v) {
    switch (below(7)) {
      case 0: return format_double("%.17e", v);
      case 1: return format_double("%.17E", v);
      case 2: return format_double("%.12f", v);
      case 3: {  // "0.25" as ".25", "-0.25" as "-.25"
        std::string s = format_double("%.17g", v);
        if (s.rfind("0.", 0) == 0) s.erase(0, 1);
        if (s.rfind("-0.", 0) == 0) s.erase(1, 1);
        return s;
      }
      case 4: {  // leading zeros
        const std::string s = format_double("%.17g", v);
        return s[0] == '-' ? "-00" + s.substr(1) : "00" + s;
      }
      case 5: {  // a trailing point on integers
        const std::string s = format_double("%.17g", v);
        return s.find_first_of(".eE") == std::string::npos ? s + "." : s;
      }
      default: return format_double("%.17g", v);
    }
  }

  double velocity() {
    switch (below(12)) {
      case 0: return 0.0;
      case 1: return -0.0;
      case 2: return pick(std::vector<double>{1e100, -1e100, 9.9e99, 1e-100, -1e-100, 1.0000000000000001e-100});
      default: return uniform(-0.5, 0.5);
    }
  }

  // N disks on a jittered grid with spacing >= 1.25, so none overlap, optionally shifted by
  // whole boxes (the reader wraps them back), in a header with the columns in any order.
  std::string valid() {
    const double box = box_;
    const auto per_side = static_cast<std::size_t>(std::floor(box / 1.25));
    const std::size_t slot_count = per_side * per_side;
    const std::size_t n = 1 + below(std::min<std::size_t>(slot_count, 60));
    std::vector<std::size_t> slots;
    if (slot_count <= 4096) {
      for (std::size_t i = 0; i < slot_count; ++i) slots.push_back(i);
      std::shuffle(slots.begin(), slots.end(), rng_);
      slots.resize(n);
    } else {
      std::set<std::size_t> chosen;
      while (chosen.size() < n) chosen.insert(below(slot_count));
      slots.assign(chosen.begin(), chosen.end());
      std::shuffle(slots.begin(), slots.end(), rng_);
    }
    const double spacing = box / static_cast<double>(per_side);
    const double jitter = 0.5 * (spacing - 1.2);
    std::vector<std::array<double, 4>> rows;
    for (const std::size_t slot : slots) {
      double x = (static_cast<double>(slot % per_side) + 0.5) * spacing + uniform(-jitter, jitter);
      double y = (static_cast<double>(slot / per_side) + 0.5) * spacing + uniform(-jitter, jitter);
      if (chance(0.1)) x += box * static_cast<double>(static_cast<int>(below(5)) - 2);
      if (chance(0.1)) y += box * static_cast<double>(static_cast<int>(below(5)) - 2);
      rows.push_back({x, y, velocity(), velocity()});
    }
    std::vector<std::string> header = {"x", "y", "vx", "vy"};
    const std::size_t extra = chance(0.3) ? 1 + below(3) : 0;
    for (std::size_t k = 0; k < extra; ++k) {
      // (Not "id": an id column places the rows, initial_state_test checks it.)
      header.push_back(pick(std::vector<std::string>{"cluster", "X", "mass", "z", "note"}));
    }
    std::shuffle(header.begin(), header.end(), rng_);
    const std::string eol = chance(0.2) ? "\r\n" : "\n";
    auto pad = [this](std::string s) {
      if (chance(0.1)) s = pick(std::vector<std::string>{" ", "\t", "  "}) + s;
      if (chance(0.1)) s += pick(std::vector<std::string>{" ", "\t", " \t"});
      return s;
    };
    auto join = [&](const std::vector<std::string>& fields) {
      std::string line;
      for (std::size_t f = 0; f < fields.size(); ++f) {
        if (f > 0) line += ',';
        line += pad(fields[f]);
      }
      return line + eol;
    };
    std::string t;
    while (chance(0.1)) t += pick(std::vector<std::string>{eol, " " + eol, "\t" + eol});
    t += join(header);
    for (const auto& row : rows) {
      while (chance(0.03)) t += pick(std::vector<std::string>{eol, "  " + eol, "\r\n"});
      std::vector<std::string> fields;
      for (const std::string& name : header) {
        if (name == "x") fields.push_back(spell(row[0]));
        else if (name == "y") fields.push_back(spell(row[1]));
        else if (name == "vx") fields.push_back(spell(row[2]));
        else if (name == "vy") fields.push_back(spell(row[3]));
        else fields.push_back(pick(std::vector<std::string>{"", "7", "abc", "-", "nan", "\xc3\xa9"}));
      }
      t += join(fields);
    }
    if (chance(0.2)) t.resize(t.size() - eol.size());  // no final end of line
    return t;
  }

  std::string nasty_token() {
    static const std::vector<std::string> tokens = {
        "", " ", "-", "--1", "+1", " 1 ", "\t1\t", "1e", "1e+", "1E-", "e5", ".", "-.", "1..2", "1e5.5",
        "0x1p3", "0x10", "0X1P-2", "1_000", "1,5", "1e308", "-1e308", "1.7976931348623157e308", "1.8e308",
        "1e309", "-1e309", "1e-320", "-1e-320", "4.9e-324", "2e-324", "1e-400", "nan", "NaN", "-nan", "inf",
        "-inf", "Infinity", "INF", "0", "-0", "00000.5", ".5", "5.", "1e0001", "9999999999999999999999",
        std::string(400, '9'), "0." + std::string(400, '0') + "1", "\xef\xbc\x91", "\xd9\xa1", "\xc3\xa9",
        "\xc3", "\xf0\x9f\x98\x80", "\xef\xbb\xbf" "1", std::string("1\0", 2), std::string("\0", 1), "\r",
        "1\r2", "\r1", "1\r", "\"1\"", "'1'", "1 2", "1\v", "\f1", "x", "vx", "1;2"};
    return pick(tokens);
  }

  std::string long_line() {
    const std::size_t n = 90'000 + below(20'000);
    switch (below(4)) {
      case 0: return std::string(n, '1');
      case 1: {
        std::string s;
        while (s.size() < n) s += "1,";
        return s;
      }
      case 2: return "1,2,3," + std::string(n, '4');
      default: {
        std::string s(n, ' ');
        for (char& c : s) c = static_cast<char>(below(256));
        return s;
      }
    }
  }

  void mutate(std::string& t) {
    const std::size_t at = below(t.size() + 1);
    switch (below(20)) {
      case 0:  // random byte
        if (!t.empty()) t[below(t.size())] = static_cast<char>(below(256));
        break;
      case 1:  // insert random bytes
        for (std::size_t k = 1 + below(4); k > 0; --k) t.insert(at, 1, static_cast<char>(below(256)));
        break;
      case 2:  // delete a range
        t.erase(at, below(12));
        break;
      case 3:  // truncate the file
        t.resize(at);
        break;
      case 4: {  // truncate one line
        const std::size_t end = t.find('\n', at);
        t.erase(at, end == std::string::npos ? std::string::npos : end - at);
        break;
      }
      case 5:
      case 6:
      case 7: {  // replace one field with a nasty token
        const std::size_t start = t.find_last_of(",\n", at == 0 ? 0 : at - 1);
        const std::size_t from = start == std::string::npos || at == 0 ? 0 : start + 1;
        const std::size_t to = t.find_first_of(",\n", from);
        t.replace(from, to == std::string::npos ? std::string::npos : to - from, nasty_token());
        break;
      }
      case 8:  // extra comma
        t.insert(at, ",");
        break;
      case 9: {  // missing comma
        const std::size_t comma = t.find(',', at);
        if (comma != std::string::npos) t.erase(comma, 1);
        break;
      }
      case 10:  // NUL bytes
        t.insert(at, std::string(1 + below(3), '\0'));
        break;
      case 11: {  // a ~100 kB line
        const std::size_t eol = t.find('\n', at);
        t.insert(eol == std::string::npos ? t.size() : eol + 1, long_line() + "\n");
        break;
      }
      case 12: {  // only the header
        const std::size_t eol = t.find('\n');
        if (eol != std::string::npos) t.resize(eol + 1);
        if (chance(0.5)) t += pick(std::vector<std::string>{"\n", " \n\n", "\r\n", "\t"});
        break;
      }
      case 13: {  // duplicated or renamed header name
        const std::size_t eol = std::min(t.find('\n'), t.size());
        const std::string header = t.substr(0, eol);
        t.replace(0, eol, header + "," + pick(std::vector<std::string>{"x", "y", "vx", "vy"}));
        if (chance(0.5)) {
          const std::size_t v = t.find("vx");
          if (v != std::string::npos && v < eol) {
            t.replace(v, 2, pick(std::vector<std::string>{"vy", "VX", "v x", "vx\xc3\xa9", ""}));
          }
        }
        break;
      }
      case 14:  // CR-only line endings
        for (char& c : t) {
          if (c == '\n') c = '\r';
        }
        break;
      case 15: {  // CRLF everywhere
        std::string out;
        for (char c : t) out += c == '\n' ? std::string("\r\n") : std::string(1, c);
        t = out;
        break;
      }
      case 16:  // unicode somewhere
        t.insert(at, pick(std::vector<std::string>{"\xc3\xa9", "\xe2\x80\x8b", "\xef\xbb\xbf", "\xf0\x9f\x98\x80",
                                                   "\xef\xbc\x91", "\xe2\x88\x92" "1", "\xc2\xa0"}));
        break;
      case 17: {  // duplicate a row (an overlap) or append a row near another
        const std::size_t start = t.rfind('\n', at == 0 ? 0 : at - 1);
        const std::size_t from = start == std::string::npos ? 0 : start + 1;
        const std::size_t end = t.find('\n', from);
        const std::string row = t.substr(from, end == std::string::npos ? std::string::npos : end - from);
        t += (t.empty() || t.back() == '\n' ? "" : "\n") + row + "\n";
        break;
      }
      case 18:  // a blank or whitespace-only line
        t.insert(at, pick(std::vector<std::string>{"\n", " \n", "\t\r\n", "\r\n", "\n\n"}));
        break;
      default:  // the header dropped
        if (const std::size_t eol = t.find('\n'); eol != std::string::npos) t.erase(0, eol + 1);
        break;
    }
  }

  std::string random_bytes() {
    static const std::string alphabet = "0123456789.,-+eE \t\r\nxyv";
    std::string t(below(300), ' ');
    const bool binary = chance(0.3);
    for (char& c : t) c = binary ? static_cast<char>(below(256)) : alphabet[below(alphabet.size())];
    if (chance(0.5)) t = pick(std::vector<std::string>{"x,y,vx,vy\n", "vy,vx,y,x\n", "x,y,vx,vy,x\n"}) + t;
    return t;
  }

  void set_box(double box) { box_ = box; }

 private:
  std::mt19937_64 rng_;
  double box_ = 10.0;
};

// ---------------------------------------------------------------------------------------

class InitialCsvFuzz : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = ::testing::TempDir() + "fractal_initial_csv_fuzz_" + info->name() + "_" +
            std::to_string(static_cast<long>(::getpid())) + ".csv";
  }
  void TearDown() override { std::remove(path_.c_str()); }

  // Writes the input, reads it and checks the property; returns the state if it was read.
  // `what` names the case in failure messages.
  std::optional<ParticleState> check(const std::string& text, double box, const std::string& what) {
    {
      // A fresh file each time: truncating and rewriting one makes ext4 flush it on close.
      std::remove(path_.c_str());
      std::ofstream out(path_, std::ios::binary);
      out.write(text.data(), static_cast<std::streamsize>(text.size()));
      if (!out) ADD_FAILURE() << "cannot write " << path_;
    }
    ++cases_;
    const Expectation expected = expect_of(text, box);
    const std::string context = what + " box=" + format_double("%.17g", box) + " input=\"" + escaped(text) + "\"";
    try {
      ParticleState s = read_initial_csv(path_, box);
      ++accepted_;
      EXPECT_NE(expected.verdict, Verdict::reject) << "accepted an invalid file: " << context;
      EXPECT_EQ(s.size(), expected.rows) << "rows lost or invented: " << context;
      EXPECT_EQ(s.velocity.size(), s.position.size()) << context;
      EXPECT_EQ(s.box_size, box) << context;
      for (std::size_t i = 0; i < s.position.size(); ++i) {
        const Vec2& p = s.position[i];
        const bool in_box = p.x() >= 0.0 && p.x() < box && p.y() >= 0.0 && p.y() < box;
        EXPECT_TRUE(in_box) << "particle " << i << " at (" << format_double("%.17g", p.x()) << ", "
                            << format_double("%.17g", p.y()) << ") outside [0, L): " << context;
        if (i < s.velocity.size()) {
          EXPECT_TRUE(std::isfinite(s.velocity[i].x()) && std::isfinite(s.velocity[i].y()))
              << "particle " << i << " has a non-finite velocity: " << context;
        }
      }
      return s;
    } catch (const InputError& e) {
      const std::string message = e.what();
      EXPECT_NE(expected.verdict, Verdict::accept) << "rejected a valid file (" << message << "): " << context;
      EXPECT_EQ(message.find('\n'), std::string::npos) << "message is not one line: \"" << escaped(message)
                                                       << "\": " << context;
      EXPECT_EQ(message.rfind(path_ + ":", 0), 0u) << "message does not start with the path: \""
                                                   << escaped(message) << "\": " << context;
      if (expected.error_line) {
        const std::string prefix = path_ + ":" + std::to_string(*expected.error_line) + ":";
        EXPECT_EQ(message.rfind(prefix, 0), 0u)
            << "expected the error on line " << *expected.error_line << ", got \"" << escaped(message)
            << "\": " << context;
      }
    } catch (const std::exception& e) {
      ADD_FAILURE() << "threw something other than InputError: " << e.what() << ": " << context;
    } catch (...) {
      ADD_FAILURE() << "threw a non-std exception: " << context;
    }
    return std::nullopt;
  }

  // Stop a campaign after a few failing cases instead of flooding the log.
  bool too_many_failures() const { return ::testing::Test::HasFailure() && ++failures_seen_ > 20; }

  std::string path_;
  std::size_t cases_ = 0, accepted_ = 0;
  mutable int failures_seen_ = 0;
};

TEST_F(InitialCsvFuzz, ValidFilesAreReadExactly) {
  Fuzzer fuzz(base_seed());
  for (int iteration = 0; iteration < 600 && !too_many_failures(); ++iteration) {
    const double box = fuzz.box();
    fuzz.set_box(box);
    const auto s = check(fuzz.valid(), box, "valid #" + std::to_string(iteration));
    ASSERT_TRUE(s.has_value()) << "valid #" << iteration << " was rejected";
  }
  EXPECT_EQ(accepted_, cases_);
}

TEST_F(InitialCsvFuzz, ValidFilesRoundTripTheirValues) {
  // %.17g values for every column: the state must hold exactly the numbers written, with
  // the positions wrapped.
  std::mt19937_64 rng(base_seed() ^ 0x9e3779b97f4a7c15ULL);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (int iteration = 0; iteration < 300 && !too_many_failures(); ++iteration) {
    const double box = 10.0 + 90.0 * unit(rng);
    const std::size_t per_side = static_cast<std::size_t>(box / 1.5);
    const std::size_t n = 1 + rng() % std::min<std::size_t>(40, per_side);
    std::string text = "x,y,vx,vy\n";
    std::vector<std::array<double, 4>> rows;
    for (std::size_t i = 0; i < n; ++i) {
      // One disk per column of the grid, so none overlap.
      const double spacing = box / static_cast<double>(per_side);
      double x = (static_cast<double>(i) + 0.5) * spacing + (unit(rng) - 0.5) * (spacing - 1.1);
      double y = unit(rng) * box;
      if (rng() % 8 == 0) x -= box * static_cast<double>(1 + rng() % 3);
      if (rng() % 8 == 0) y += box * static_cast<double>(1 + rng() % 3);
      rows.push_back({x, y, unit(rng) - 0.5, (rng() % 16 == 0) ? 1e99 : unit(rng) - 0.5});
      text += format_double("%.17g", x) + "," + format_double("%.17g", y) + "," +
              format_double("%.17g", rows.back()[2]) + "," + format_double("%.17g", rows.back()[3]) + "\n";
    }
    const auto s = check(text, box, "round trip #" + std::to_string(iteration));
    ASSERT_TRUE(s.has_value());
    ASSERT_EQ(s->size(), n);
    for (std::size_t i = 0; i < n; ++i) {
      EXPECT_EQ(s->position[i].x(), wrap(rows[i][0], box)) << "row " << i << " of #" << iteration;
      EXPECT_EQ(s->position[i].y(), wrap(rows[i][1], box)) << "row " << i << " of #" << iteration;
      EXPECT_EQ(s->velocity[i].x(), rows[i][2]) << "row " << i << " of #" << iteration;
      EXPECT_EQ(s->velocity[i].y(), rows[i][3]) << "row " << i << " of #" << iteration;
    }
  }
}

TEST_F(InitialCsvFuzz, MutatedFilesAreReadOrRejectedCleanly) {
  Fuzzer fuzz(base_seed() + 1);
  for (int iteration = 0; iteration < 2500 && !too_many_failures(); ++iteration) {
    const double box = fuzz.box();
    fuzz.set_box(box);
    std::string text = fuzz.valid();
    for (std::size_t k = 1 + fuzz.below(4); k > 0; --k) fuzz.mutate(text);
    check(text, box, "mutation #" + std::to_string(iteration));
  }
  // The campaign must exercise both outcomes.
  EXPECT_GT(accepted_, cases_ / 50);
  EXPECT_LT(accepted_, cases_ - cases_ / 50);
}

TEST_F(InitialCsvFuzz, RandomBytesAreRejectedCleanly) {
  Fuzzer fuzz(base_seed() + 2);
  for (int iteration = 0; iteration < 800 && !too_many_failures(); ++iteration) {
    check(fuzz.random_bytes(), fuzz.box(), "random #" + std::to_string(iteration));
  }
}

// Hand-written edge cases in a box of side 10, and whether the reader must accept them
// (nullopt: either outcome, the property alone is checked).
struct Case {
  const char* name;
  std::string text;
  std::optional<bool> accept;
};

TEST_F(InitialCsvFuzz, Regressions) {
  using namespace std::string_literals;
  const std::vector<Case> cases = {
      {"only header", "x,y,vx,vy\n", false},
      {"only header and blank lines", "x,y,vx,vy\n\n \r\n\t\n", false},
      {"blank lines before the header", "\n \n\r\nx,y,vx,vy\n1,1,0,0\n", true},
      {"no final newline", "x,y,vx,vy\n1,1,0,0", true},
      {"CR-only line endings are one header line", "x,y,vx,vy\r1,1,0,0\r5,5,0,0\r", false},
      {"CR inside a field", "x,y,vx,vy\n1\r2,1,0,0\n", false},
      {"spaces around fields", "x , y , vx , vy\n 1 ,\t1\t, 0 , 0 \n", true},
      {"hex float", "x,y,vx,vy\n0x1p3,1,0,0\n", false},
      {"leading plus", "x,y,vx,vy\n+1,1,+.5,+0\n", true},
      {"plus and minus", "x,y,vx,vy\n+-1,1,0,0\n", false},
      {"two pluses", "x,y,vx,vy\n++1,1,0,0\n", false},
      {"lone plus", "x,y,vx,vy\n+,1,0,0\n", false},
      {"bare exponent", "x,y,vx,vy\n1e,1,0,0\n", false},
      {"lone minus", "x,y,vx,vy\n-,1,0,0\n", false},
      {"empty field", "x,y,vx,vy\n,1,0,0\n", false},
      {"extra comma", "x,y,vx,vy\n1,1,0,0,\n", false},
      {"missing comma", "x,y,vx,vy\n1,1,00\n", false},
      {"NUL in a field", "x,y,vx,vy\n1\0,1,0,0\n"s, false},
      {"NUL line", "x,y,vx,vy\n1,1,0,0\n\0\n"s, false},
      {"inf", "x,y,vx,vy\n1,1,inf,0\n", false},
      {"nan spelled NaN", "x,y,vx,vy\n1,1,0,NaN\n", false},
      {"overflow", "x,y,vx,vy\n1,1,1e309,0\n", false},
      {"largest double velocity is above the speed limit", "x,y,vx,vy\n1,1,1.7976931348623157e308,-1e308\n", false},
      {"speed at the limit", "x,y,vx,vy\n1,1,1e100,-1e100\n", true},
      {"huge position is rejected", "x,y,vx,vy\n1e308,-1e308,0,0\n", false},
      {"far position wraps into the box", "x,y,vx,vy\n1e9,-1e9,0,0\n", true},
      {"subnormal velocity (its square underflows)", "x,y,vx,vy\n1,1,1e-320,0\n", false},
      {"speed at the lower limit", "x,y,vx,vy\n1,1,1e-100,-1e-100\n", true},
      {"speed just below the lower limit", "x,y,vx,vy\n1,1,0,9.9e-101\n", false},
      {"tiny negative position wraps to 0, not L", "x,y,vx,vy\n-1e-320,-1e-17,0,0\n", true},
      {"position exactly L", "x,y,vx,vy\n10,10,0,0\n", true},
      {"negative zero", "x,y,vx,vy\n-0,-0.0,-0,0\n", true},
      {"unicode minus", "x,y,vx,vy\n\xe2\x88\x92" "1,1,0,0\n", false},
      {"fullwidth digit", "x,y,vx,vy\n\xef\xbc\x91,1,0,0\n", false},
      {"UTF-8 BOM before the header", "\xef\xbb\xbfx,y,vx,vy\n1,1,0,0\n", true},
      {"UTF-8 BOM after blank lines is no BOM", "\n\xef\xbb\xbfx,y,vx,vy\n1,1,0,0\n", false},
      {"unicode in an ignored column", "x,y,vx,vy,name\n1,1,0,0,\xc3\xa9t\xc3\xa9\n", true},
      {"header names are case sensitive", "X,Y,VX,VY\n1,1,0,0\n", false},
      {"quoted header", "\"x\",\"y\",\"vx\",\"vy\"\n1,1,0,0\n", false},
      {"overlap across the boundary", "x,y,vx,vy\n0.2,5,0,0\n9.7,5,0,0\n", false},
      {"touching disks do not overlap", "x,y,vx,vy\n1,1,0,0\n2,1,0,0\n", true},
      {"same place after wrapping", "x,y,vx,vy\n1,1,0,0\n11,-9,0,0\n", false},
      {"100 kB field", "x,y,vx,vy\n1,1,0,0." + std::string(100'000, '7') + "\n", true},
      {"100 kB integer overflows", "x,y,vx,vy\n1,1,0," + std::string(100'000, '7') + "\n", false},
      {"100 kB ignored column", "x,y,vx,vy,note\n1,1,0,0," + std::string(100'000, ',') + "\n", false},
      {"100 kB ignored field", "x,y,vx,vy,note\n1,1,0,0," + std::string(100'000, 'n') + "\n", true},
      {"100 kB garbage line", "x,y,vx,vy\n" + std::string(100'000, 'q') + "\n", false},
      {"required column named twice", "x,y,vx,vy,x\n1,1,0,0,5\n", std::nullopt},
      {"required column named twice, first", "x,x,y,vx,vy\n1,2,3,0,0\n", std::nullopt},
      {"underflow to zero", "x,y,vx,vy\n1,1,1e-400,0\n", std::nullopt},
      {"100 kB of digits after a decimal point", "x,y,vx,vy\n1." + std::string(100'000, '5') + ",1,0,0\n", true},
  };
  for (const Case& c : cases) {
    const auto s = check(c.text, 10.0, c.name);
    if (c.accept) {
      EXPECT_EQ(s.has_value(), *c.accept) << c.name;
    }
  }
}

TEST_F(InitialCsvFuzz, UnreadablePathsAreInputErrorsNamingThePath) {
  for (const std::string& path : {::testing::TempDir() + "fractal_no_such_dir/none.csv", ::testing::TempDir()}) {
    try {
      read_initial_csv(path, 10.0);
      ADD_FAILURE() << "read " << path;
    } catch (const InputError& e) {
      const std::string message = e.what();
      EXPECT_EQ(message.rfind(path + ":", 0), 0u) << message;
      EXPECT_EQ(message.find('\n'), std::string::npos) << message;
    } catch (...) {
      ADD_FAILURE() << "threw something other than InputError for " << path;
    }
  }
}

}  // namespace
}  // namespace fractal
