#include "io/packing.hpp"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <sstream>
#include <stdexcept>

#include "core/types.hpp"
#include "io/atomic_file.hpp"
#include "temp_dir.hpp"

namespace flexdem {
namespace {

/// Values whose shortest decimal form needs all 17 digits, plus awkward ones.
template <int Dim>
ParticleStore<Dim> awkward_store() {
  ParticleStore<Dim> s;
  for (int i = 0; i < 5; ++i) {
    Vec<Dim> x;
    for (int d = 0; d < Dim; ++d) x[d] = std::nextafter(0.1 * (i + 1), 1.0) * (d % 2 ? -1.0 : 1.0) + d / 3.0;
    s.add(static_cast<ParticleId>(i), x, 1.0 / (7.0 + i), 2650.0);
  }
  s.position[0][0] = -0.0;
  s.position[1][Dim - 1] = 1e-300;
  return s;
}

template <int Dim>
void expect_bit_identical_round_trip() {
  test::TempDir dir;
  const auto s = awkward_store<Dim>();
  write_packing(dir / "p.csv", s);
  const auto rows = read_packing<Dim>(dir / "p.csv");
  ASSERT_EQ(rows.size(), s.n_local);
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (int d = 0; d < Dim; ++d)
      EXPECT_EQ(std::bit_cast<std::uint64_t>(rows[i].x[d]), std::bit_cast<std::uint64_t>(s.position[i][d]))
          << "particle " << i << " axis " << d;
    EXPECT_EQ(std::bit_cast<std::uint64_t>(rows[i].r), std::bit_cast<std::uint64_t>(s.radius[i]));
  }
}

TEST(Packing, A2DPackingReadsBackBitIdentical) { expect_bit_identical_round_trip<2>(); }
TEST(Packing, A3DPackingReadsBackBitIdentical) { expect_bit_identical_round_trip<3>(); }

TEST(Packing, GhostSlotsAreNotWritten) {
  test::TempDir dir;
  auto s = awkward_store<2>();
  s.n_local = 3;  // the last two slots act as ghosts
  write_packing(dir / "p.csv", s);
  EXPECT_EQ(read_packing<2>(dir / "p.csv").size(), 3u);
}

TEST(Packing, A2DFileGivenToThe3DReaderNamesTheExpectedColumns) {
  test::TempDir dir;
  write_packing(dir / "p.csv", awkward_store<2>());
  try {
    (void)read_packing<3>(dir / "p.csv");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("'x,y,z,r'"), std::string::npos) << msg;
    EXPECT_NE(msg.find("2D packing"), std::string::npos) << msg;
  }
  write_packing(dir / "p3.csv", awkward_store<3>());
  try {
    (void)read_packing<2>(dir / "p3.csv");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("'x,y,r'"), std::string::npos) << e.what();
  }
}

TEST(Packing, BadRadiiAndNonFiniteValuesAreReportedWithTheirLine) {
  test::TempDir dir;
  const auto expect_error = [&](const std::string& text, const std::string& part) {
    write_file_atomic(dir / "p.csv", text);
    try {
      (void)read_packing<2>(dir / "p.csv");
      ADD_FAILURE() << "expected InputError for: " << text;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
    }
  };
  expect_error("x,y,r\n0,0,1\n1,1,0\n", "line 3: radius 0 must be > 0");
  expect_error("x,y,r\n0,0,-1\n", "line 2: radius -1 must be > 0");
  expect_error("x,y,r\n0,0,1\n0,nan,1\n", "line 3, column 'y'");
  expect_error("x,y,r\n0,inf,1\n", "not a finite number");
  expect_error("x,y,r\n0,zero,1\n", "line 2, column 'y'");
}

TEST(Packing, LammpsData3DListsEveryAtomWithDiameterAndDensity) {
  test::TempDir dir;
  ParticleStore<3> s;
  s.add(0, Vec3{{0.5, 0.25, 0.75}}, 0.1, 2650.0);
  s.add(7, Vec3{{0.2, 0.3, 0.4}}, 0.05, 2650.0, 1);
  write_lammps_data(dir / "s.data", s, Vec3{{0, 0, 0}}, Vec3{{1, 1, 1}}, 2650.0);
  const std::string text = read_file(dir / "s.data");
  EXPECT_NE(text.find("\n2 atoms\n2 atom types\n"), std::string::npos) << text;
  EXPECT_NE(text.find("\n0 1 xlo xhi\n0 1 ylo yhi\n0 1 zlo zhi\n"), std::string::npos) << text;
  EXPECT_NE(text.find("\nAtoms # sphere\n\n1 1 0.20000000000000001 2650 0.5 0.25 0.75\n"
                      "8 2 0.10000000000000001 2650 0.20000000000000001 0.29999999999999999 "
                      "0.40000000000000002\n"),
            std::string::npos)
      << text;
}

TEST(Packing, LammpsData2DUsesAThinZBoxAndKeepsTheDiskMass) {
  test::TempDir dir;
  ParticleStore<2> s;
  s.add(3, Vec2{{1.5, 2.0}}, 0.25, 2000.0);
  write_lammps_data(dir / "s.data", s, Vec2{{0, 0}}, Vec2{{4, 4}}, 2000.0);
  const std::string text = read_file(dir / "s.data");
  EXPECT_NE(text.find("\n-0.5 0.5 zlo zhi\n"), std::string::npos) << text;
  // LAMMPS mass = rho * 4/3 pi r^3 must equal flexdem's 2000 * pi r^2: rho = 0.75 * 2000 / 0.25 = 6000.
  EXPECT_NE(text.find("\n4 1 0.5 6000 1.5 2 0\n"), std::string::npos) << text;
  EXPECT_NEAR(6000.0 * 4.0 / 3.0 * kPi * std::pow(0.25, 3), s.mass[0], 1e-9);
}

TEST(Packing, LammpsDataRejectsAParticleOutsideTheBox) {
  test::TempDir dir;
  ParticleStore<2> s;
  s.add(0, Vec2{{5.0, 1.0}}, 0.25, 2000.0);
  EXPECT_THROW(write_lammps_data(dir / "s.data", s, Vec2{{0, 0}}, Vec2{{4, 4}}, 2000.0), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(dir / "s.data"));
}

}  // namespace
}  // namespace flexdem
