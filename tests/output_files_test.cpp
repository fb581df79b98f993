// Output files: numbers round-trip exactly and a failed write leaves the target untouched.
#include "fractal/output_files.hpp"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <charconv>
#include <cstring>
#include <cmath>

#include "fractal/initial_state.hpp"

namespace fractal {
namespace {

TEST(FormatDouble, RoundTripsExactly) {
  std::mt19937_64 rng(9);
  for (int i = 0; i < 10000; ++i) {
    double v;
    const std::uint64_t bits = rng();
    std::memcpy(&v, &bits, sizeof v);
    if (!std::isfinite(v)) continue;
    const std::string text = format_double(v);
    double back = 0.0;
    std::from_chars(text.data(), text.data() + text.size(), back);
    EXPECT_EQ(back, v) << text;
  }
}

TEST(WriteAtomically, ReplacesTheFileAndLeavesNoTemporary) {
  const std::string dir = ::testing::TempDir() + "fractal_out_test";
  std::filesystem::remove_all(dir);
  ensure_output_directory(dir);
  const std::string path = dir + "/a.csv";
  write_atomically(path, [](std::ostream& out) { out << "first\n"; });
  write_atomically(path, [](std::ostream& out) { out << "second\n"; });
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "second");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), {}), 1);
  std::filesystem::remove_all(dir);
}

TEST(WriteAtomically, FailureKeepsTheOldFile) {
  const std::string dir = ::testing::TempDir() + "fractal_out_fail";
  std::filesystem::remove_all(dir);
  ensure_output_directory(dir);
  const std::string path = dir + "/keep.csv";
  write_atomically(path, [](std::ostream& out) { out << "kept\n"; });
  EXPECT_THROW(write_atomically(path, [](std::ostream& out) { out.setstate(std::ios::badbit); }), InputError);
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "kept");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), {}), 1);
  std::filesystem::remove_all(dir);
}

namespace {
std::string first_line(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);
  return line;
}
}  // namespace

// Staged files replace the old ones only at commit(), all of them; a failure before then (a
// later file that cannot be written) leaves every old file as it was, and no temporary.
TEST(StagedFiles, ReplaceTheOldFilesOnlyTogether) {
  const std::string dir = ::testing::TempDir() + "fractal_staged";
  std::filesystem::remove_all(dir);
  ensure_output_directory(dir);
  write_atomically(dir + "/a.csv", [](std::ostream& out) { out << "old a\n"; });
  write_atomically(dir + "/b.csv", [](std::ostream& out) { out << "old b\n"; });
  {
    StagedFiles staged;
    staged.write(dir + "/a.csv", [](std::ostream& out) { out << "new a\n"; });
    EXPECT_EQ(first_line(dir + "/a.csv"), "old a");  // staged, not yet in place
    EXPECT_THROW(staged.write(dir + "/b.csv", [](std::ostream& out) { out.setstate(std::ios::badbit); }), InputError);
  }  // dropped without commit()
  {
    StagedFiles staged;
    EXPECT_THROW(staged.write(dir + "/c.csv", [](std::ostream&) { throw InputError("writer failed"); }), InputError);
  }
  EXPECT_EQ(first_line(dir + "/a.csv"), "old a");
  EXPECT_EQ(first_line(dir + "/b.csv"), "old b");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), {}), 2);  // no temporary left
  {
    StagedFiles staged;
    staged.write(dir + "/a.csv", [](std::ostream& out) { out << "new a\n"; });
    staged.write(dir + "/b.csv", [](std::ostream& out) { out << "new b\n"; });
    staged.write(dir + "/c.csv", [](std::ostream& out) { out << "new c\n"; });
    staged.commit();
  }
  EXPECT_EQ(first_line(dir + "/a.csv"), "new a");
  EXPECT_EQ(first_line(dir + "/b.csv"), "new b");
  EXPECT_EQ(first_line(dir + "/c.csv"), "new c");
  EXPECT_EQ(std::distance(std::filesystem::directory_iterator(dir), {}), 3);
  std::filesystem::remove_all(dir);
}

TEST(EnsureOutputDirectory, AFileInTheWayIsAnError) {
  const std::string file = ::testing::TempDir() + "fractal_not_a_dir";
  std::ofstream(file) << "x";
  EXPECT_THROW(ensure_output_directory(file), InputError);
  std::filesystem::remove(file);
}

TEST(ParticlesCsv, HasTheDocumentedHeader) {
  ParticleState s;
  s.box_size = 10;
  s.position = {Vec2(1, 2)};
  s.velocity = {Vec2(0.25, -0.5)};
  std::ostringstream out;
  write_particles_csv(out, s);
  EXPECT_EQ(out.str(), "id,x,y,vx,vy\n0,1,2,0.25,-0.5\n");
}

// Large files are formatted in blocks of rows on the task pool: every row once, in order,
// across block and wave boundaries (the sizes here span several of each), on any thread count.
TEST(ParticlesCsv, ManyRowsComeOutInOrderExactly) {
  ParticleState s;
  s.box_size = 1000;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1000.0);
  const std::size_t n = 2 * 16 * 4096 + 4097;
  for (std::size_t i = 0; i < n; ++i) {
    s.position.emplace_back(u(rng), u(rng));
    s.velocity.emplace_back(u(rng), u(rng));
  }
  std::ostringstream out;
  write_particles_csv(out, s);
  std::istringstream in(out.str());
  std::string line;
  std::getline(in, line);
  EXPECT_EQ(line, "id,x,y,vx,vy");
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_TRUE(std::getline(in, line)) << "row " << i << " missing";
    const std::string expected = std::to_string(i) + "," + format_double(s.position[i].x()) + "," +
                                 format_double(s.position[i].y()) + "," + format_double(s.velocity[i].x()) + "," +
                                 format_double(s.velocity[i].y());
    ASSERT_EQ(line, expected) << "row " << i;
  }
  EXPECT_FALSE(std::getline(in, line));
}

TEST(TimeSeriesCsv, HasTheWeightAverageColumn) {
  std::ostringstream out;
  write_time_series_csv(out, {{.time = 0.0, .clusters = 4, .mean_cluster_size = 1.0, .weight_average_cluster_size = 1.0,
                              .kinetic_energy_per_particle = 0.125},
                             {.time = 2.5, .clusters = 2, .mean_cluster_size = 2.0, .weight_average_cluster_size = 2.5,
                              .kinetic_energy_per_particle = 0.0625}});
  EXPECT_EQ(out.str(),
            "time,clusters,mean_cluster_size,weight_average_cluster_size,kinetic_energy_per_particle\n"
            "0,4,1,1,0.125\n2.5,2,2,2.5,0.0625\n");
}

Snapshot two_particle_snapshot() {
  Snapshot s;
  s.time = 12.5;
  s.clusters = 1;
  s.state.box_size = 10;
  s.state.position = {Vec2(1, 2), Vec2(1.5, 2.866025403784439)};
  s.state.velocity = {Vec2(0.25, -0.5), Vec2(0.25, -0.5)};
  s.cluster_of = {1, 1};
  return s;
}

TEST(SnapshotXyz, IsExtendedXyzWithTheBoxTimeAndClusters) {
  std::ostringstream out;
  write_snapshot_xyz(out, two_particle_snapshot());
  std::istringstream in(out.str());
  std::string count, comment, line;
  std::getline(in, count);
  std::getline(in, comment);
  EXPECT_EQ(count, "2");
  EXPECT_NE(comment.find("Lattice=\"10 0 0 0 10 0 0 0 1\""), std::string::npos) << comment;
  EXPECT_NE(comment.find("pbc=\"T T F\""), std::string::npos) << comment;
  EXPECT_NE(comment.find("Properties=species:S:1:pos:R:3:radius:R:1:cluster:I:1:velo:R:3"), std::string::npos);
  EXPECT_NE(comment.find(" Time=12.5 "), std::string::npos) << comment;
  EXPECT_NE(comment.find(" clusters=1 "), std::string::npos) << comment;
  std::getline(in, line);
  EXPECT_EQ(line, "P 1 2 0 0.5 1 0.25 -0.5 0");
  std::getline(in, line);
  EXPECT_EQ(line, "P 1.5 2.866025403784439 0 0.5 1 0.25 -0.5 0");
  EXPECT_FALSE(std::getline(in, line));
}

TEST(SnapshotCsv, HasParticleVelocityAndCluster) {
  std::ostringstream out;
  write_snapshot_csv(out, two_particle_snapshot());
  EXPECT_EQ(out.str(), "particle,x,y,vx,vy,cluster\n0,1,2,0.25,-0.5,1\n1,1.5,2.866025403784439,0.25,-0.5,1\n");
}

}  // namespace
}  // namespace fractal
