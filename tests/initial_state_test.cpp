// Initial states: lattices for any N up to their packing limits, seeded velocities with zero
// total momentum, and the CSV reader's errors, each naming the line.
#include "fractal/initial_state.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <unistd.h>

#include "fractal/overlap.hpp"

namespace fractal {
namespace {

TEST(Lattice, AnyParticleCountFitsWithoutOverlap) {
  for (const std::size_t n : {1, 2, 3, 7, 10, 99, 1000, 1001, 4097}) {
    for (const Lattice lattice : {Lattice::square, Lattice::hexagonal}) {
      const ParticleState s = make_lattice(n, box_size_for(n, 0.3), lattice);
      ASSERT_EQ(s.size(), n);
      EXPECT_FALSE(find_overlap(s).has_value()) << n << " " << to_string(lattice);
      for (const Vec2& p : s.position) {
        EXPECT_GE(p.x(), 0.0);
        EXPECT_LT(p.x(), s.box_size);
        EXPECT_GE(p.y(), 0.0);
        EXPECT_LT(p.y(), s.box_size);
      }
    }
  }
}

TEST(Lattice, SquareHoldsUpToPiOverFourForAPerfectSquare) {
  EXPECT_NO_THROW(make_lattice(10000, box_size_for(10000, kSquareLatticeLimit), Lattice::square));
  EXPECT_NO_THROW(make_lattice(10000, box_size_for(10000, 0.78), Lattice::square));
  try {
    make_lattice(10000, box_size_for(10000, 0.8), Lattice::square);
    FAIL() << "expected an error";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("hexagonal"), std::string::npos) << e.what();
  }
}

TEST(Lattice, HexagonalHoldsDenserPackings) {
  EXPECT_NO_THROW(make_lattice(10000, box_size_for(10000, 0.85), Lattice::hexagonal));
  EXPECT_THROW(make_lattice(10000, box_size_for(10000, 0.95), Lattice::hexagonal), InputError);
}

TEST(Velocities, StreamIsDefinedByTheSeedAndMomentumIsRemoved) {
  ParticleState a = make_lattice(500, 100.0, Lattice::square), b = a, c = a;
  assign_random_velocities(a, 42);
  assign_random_velocities(b, 42);
  assign_random_velocities(c, 43);
  EXPECT_EQ(a.velocity, b.velocity);
  EXPECT_NE(a.velocity, c.velocity);
  Vec2 total = Vec2::Zero();
  for (const Vec2& v : a.velocity) {
    total += v;
    EXPECT_LE(std::abs(v.x()), 1.0);
  }
  EXPECT_LT(total.norm(), 1e-12);
}

class CsvTest : public ::testing::Test {
 protected:
  std::string write(const std::string& text) {
    // One file per test and process: ctest runs the cases in parallel.
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = ::testing::TempDir() + "fractal_csv_test_" + info->name() + "_" +
            std::to_string(static_cast<long>(::getpid())) + ".csv";
    std::ofstream(path_) << text;
    return path_;
  }
  std::string error_of(const std::string& text, double box = 10.0) {
    try {
      read_initial_csv(write(text), box);
    } catch (const InputError& e) {
      return e.what();
    }
    return "";
  }
  void TearDown() override { std::remove(path_.c_str()); }
  std::string path_;
};

TEST_F(CsvTest, ReadsRowsInOrderAndWrapsPositions) {
  const ParticleState s = read_initial_csv(write("x,y,vx,vy\n1,2,0.5,-0.5\n12,-1,0,0\n"), 10.0);
  ASSERT_EQ(s.size(), 2u);
  EXPECT_EQ(s.position[0], Vec2(1, 2));
  EXPECT_EQ(s.velocity[0], Vec2(0.5, -0.5));
  EXPECT_EQ(s.position[1], Vec2(2, 9));
}

TEST_F(CsvTest, AcceptsColumnsInAnyOrderAndCrLf) {
  const ParticleState s = read_initial_csv(write("vy,vx,y,x\r\n1,2,3,4\r\n"), 10.0);
  EXPECT_EQ(s.position[0], Vec2(4, 3));
  EXPECT_EQ(s.velocity[0], Vec2(2, 1));
}

TEST_F(CsvTest, ErrorsNameTheLine) {
  EXPECT_NE(error_of("x,y,vx\n1,2,3\n").find(":1: header lacks column 'vy'"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,2,3,4\n5,abc,0,0\n").find(":3: column 'y'"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,2,nan,4\n").find(":2: column 'vx' is not finite"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,2,3,inf\n").find(":2: column 'vy' is not finite"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,2,3\n").find(":2: expected 4 fields"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,1,0,0\n5,5,0,0\n1.5,1,0,0\n").find(":4: particle 2 overlaps particle 0"),
            std::string::npos);
  EXPECT_NE(error_of("").find("empty file"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy,x\n1,1,0,0,5\n").find(":1: header names column 'x' twice"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,1,1e309,0\n").find("is out of range"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,1,1e160,0\n").find("speed"), std::string::npos);
  const std::string nul = error_of(std::string("x,y,vx,vy\n1,\0abc,0,0\n", 20));
  EXPECT_NE(nul.find("\\x00abc"), std::string::npos) << nul;
  EXPECT_NE(error_of("x,y,vx,vy\n").find("no particles"), std::string::npos);
}

// A nonzero speed component whose square underflows is refused (a run with one hung in the
// narrow phase, counting periodic images); 1e-100 itself is read.
TEST_F(CsvTest, RefusesSpeedsWhoseSquareUnderflows) {
  const std::string tiny = error_of("x,y,vx,vy\n1,1,1e-300,0\n3,3,0,0\n");
  EXPECT_NE(tiny.find(":2: speed component 1e-300 below 1e-100 (other than 0)"), std::string::npos) << tiny;
  EXPECT_NE(error_of("x,y,vx,vy\n1,1,0,0\n3,3,0,-1e-200\n").find(":3: speed component"), std::string::npos);
  const ParticleState s = read_initial_csv(write("x,y,vx,vy\n1,1,1e-100,0\n3,3,0,-0\n"), 10.0);
  EXPECT_EQ(s.velocity[0], Vec2(1e-100, 0));
}

// What spreadsheets write: a byte order mark before the header, '+' before a number.
TEST_F(CsvTest, ReadsAByteOrderMarkAndPlusSigns) {
  const ParticleState s = read_initial_csv(write("\xEF\xBB\xBFx,y,vx,vy\n+1,2,+0.5,-0.5\n"), 10.0);
  ASSERT_EQ(s.size(), 1u);
  EXPECT_EQ(s.position[0], Vec2(1, 2));
  EXPECT_EQ(s.velocity[0], Vec2(0.5, -0.5));
  EXPECT_NE(error_of("x,y,vx,vy\n+-1,2,0,0\n").find("column 'x'"), std::string::npos);
  EXPECT_NE(error_of("x,y,vx,vy\n1,2,++0,0\n").find("column 'vx'"), std::string::npos);
}

// Positions outside [0, L) are wrapped, and the warning counts them.
TEST_F(CsvTest, WarnsOfWrappedPositions) {
  std::string warning;
  const ParticleState s = read_initial_csv(write("x,y,vx,vy\n5,5,0,0\n30,1,0,0\n-0.5,3,0,0\n"), 10.0, &warning);
  EXPECT_EQ(s.position[1], Vec2(0, 1));
  EXPECT_EQ(s.position[2], Vec2(9.5, 3));
  EXPECT_NE(warning.find("2 positions outside [0, L) wrapped into the periodic box (the first on line 3)"),
            std::string::npos)
      << warning;
  warning = "x";
  read_initial_csv(write("x,y,vx,vy\n5,5,0,0\n0,9.5,0,0\n"), 10.0, &warning);
  EXPECT_EQ(warning, "");
}

TEST_F(CsvTest, AnIdColumnPlacesEachRow) {
  const ParticleState s = read_initial_csv(write("id,x,y,vx,vy\n2,5,5,0,1\n0,1,1,0,0\n1,3,3,1,0\n"), 10.0);
  ASSERT_EQ(s.size(), 3u);
  EXPECT_EQ(s.position[0], Vec2(1, 1));
  EXPECT_EQ(s.position[1], Vec2(3, 3));
  EXPECT_EQ(s.velocity[1], Vec2(1, 0));
  EXPECT_EQ(s.position[2], Vec2(5, 5));
  EXPECT_EQ(s.velocity[2], Vec2(0, 1));
}

// Another id column (1-based, repeated, labels) is ignored, rows in file order, and the
// warning names the first id that is not 0 ... N - 1 once each.
TEST_F(CsvTest, AnyOtherIdColumnIsIgnoredWithAWarning) {
  const auto read = [&](const std::string& text, std::string& warning) { return read_initial_csv(write(text), 10.0, &warning); };
  std::string warning;
  ParticleState s = read("id,x,y,vx,vy\n1,5,5,0,0\n2,1,1,0,0\n", warning);
  EXPECT_EQ(s.position[0], Vec2(5, 5));
  EXPECT_NE(warning.find("line 3: id '2' is beyond N - 1 = 1"), std::string::npos) << warning;
  warning.clear();
  s = read("id,x,y,vx,vy\n0,5,5,0,0\n0,1,1,0,0\n", warning);
  EXPECT_EQ(s.position[1], Vec2(1, 1));
  EXPECT_NE(warning.find("line 3: id '0' again (first on line 2)"), std::string::npos) << warning;
  warning.clear();
  s = read("id,x,y,vx,vy\nb,5,5,0,0\na,1,1,0,0\n", warning);
  EXPECT_EQ(s.position[0], Vec2(5, 5));
  EXPECT_NE(warning.find("line 2: id 'b' is not a whole number"), std::string::npos) << warning;
  EXPECT_NE(warning.find("ignored"), std::string::npos) << warning;
  warning.clear();
  read("id,x,y,vx,vy\n1,5,5,0,0\n0,1,1,0,0\n", warning);
  EXPECT_EQ(warning, "");
  EXPECT_NE(error_of("id,x,y,vx,vy,id\n0,1,1,0,0,0\n").find("names column 'id' twice"), std::string::npos);
  // The overlap message names the lines of the rows, wherever their ids put them.
  EXPECT_NE(error_of("id,x,y,vx,vy\n1,1,1,0,0\n0,1.5,1,0,0\n").find(":2: particle 1 overlaps particle 0 (line 3)"),
            std::string::npos);
}

TEST_F(CsvTest, OverlapAcrossTheBoundaryIsFound) {
  EXPECT_NE(error_of("x,y,vx,vy\n0.2,5,0,0\n9.9,5,0,0\n").find("overlaps"), std::string::npos);
}

TEST(CsvFile, MissingFileIsAClearError) {
  EXPECT_THROW(read_initial_csv("/nonexistent/file.csv", 10.0), InputError);
}

}  // namespace
}  // namespace fractal
