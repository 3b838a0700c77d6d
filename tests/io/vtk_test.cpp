#include "io/vtk.hpp"

#include <gtest/gtest.h>

#include <cstdlib>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "io/atomic_file.hpp"
#include "temp_dir.hpp"

namespace flexdem {
namespace {

/// Text between the opening tag of the DataArray called `name` and its end tag.
std::string array_text(const std::string& file, const std::string& name) {
  const auto at = file.find("Name=\"" + name + "\"");
  if (at == std::string::npos) return "<no array " + name + ">";
  const auto begin = file.find('>', at) + 1;
  return file.substr(begin, file.find("</DataArray>", begin) - begin);
}

/// Text of the (unnamed) coordinate array inside <Points>.
std::string points_text(const std::string& file) {
  const auto begin = file.find('>', file.find("<DataArray", file.find("<Points>"))) + 1;
  return file.substr(begin, file.find("</DataArray>", begin) - begin);
}

std::vector<double> numbers(const std::string& text) {
  std::istringstream in(text);
  std::vector<double> out;
  for (double v; in >> v;) out.push_back(v);
  return out;
}

ParticleStore<2> three_disks() {
  ParticleStore<2> s;
  s.add(10, Vec2{{0.0, 0.0}}, 0.5, 1000.0);
  s.add(11, Vec2{{1.0, 0.0}}, 0.1 + 0.2, 1000.0);  // 0.30000000000000004: needs 17 digits
  s.add(12, Vec2{{2.0, 1.0}}, 0.25, 1000.0);
  s.velocity[1] = Vec2{{1.5, -2.0}};
  s.omega[2] = Vec<1>{{3.0}};
  s.position[2] += Vec2{{0.125, 0.0}};
  return s;
}

TEST(Vtk, ParticleFileHasOnePointPerParticleAndTheExactRadii) {
  test::TempDir dir;
  const auto s = three_disks();
  const std::vector<ScalarArray> extra{{"contacts", {0.0, 2.0, 1.0}}};
  write_particles_vtp(dir / "p.vtp", s, extra);
  const std::string text = read_file(dir / "p.vtp");
  EXPECT_NE(text.find("NumberOfPoints=\"3\" NumberOfVerts=\"3\""), std::string::npos);
  EXPECT_EQ(numbers(array_text(text, "radius")), (std::vector<double>{0.5, 0.1 + 0.2, 0.25}));
  EXPECT_EQ(numbers(array_text(text, "id")), (std::vector<double>{10, 11, 12}));
  EXPECT_EQ(numbers(array_text(text, "velocity")), (std::vector<double>{0, 0, 0, 1.5, -2, 0, 0, 0, 0}));
  EXPECT_EQ(numbers(array_text(text, "omega")), (std::vector<double>{0, 0, 0, 0, 0, 0, 0, 0, 3}));
  EXPECT_EQ(numbers(array_text(text, "displacement")), (std::vector<double>{0, 0, 0, 0, 0, 0, 0.125, 0, 0}));
  EXPECT_EQ(numbers(array_text(text, "contacts")), (std::vector<double>{0, 2, 1}));
}

TEST(Vtk, AnExtraArrayOfTheWrongLengthIsRejected) {
  test::TempDir dir;
  const std::vector<ScalarArray> extra{{"contacts", {1.0}}};
  EXPECT_THROW(write_particles_vtp(dir / "p.vtp", three_disks(), extra), std::invalid_argument);
}

TEST(Vtk, WallFile2DListsActiveSegmentsAndPlanesAsLines) {
  test::TempDir dir;
  Walls<2> w;
  const NodeId a = w.add_node(Vec2{{0, 0}}), b = w.add_node(Vec2{{1, 0}}), c = w.add_node(Vec2{{1, 1}});
  w.add_piece({a, b}, 1);
  const PieceId retired = w.add_piece({b, c}, 1);
  w.add_piece({c, a}, 2);
  Plane<2> floor;
  floor.point = Vec2{{0, -1}};
  floor.normal = Vec2{{0, 1}};
  const PieceId plane = w.add_plane(floor, 3);
  w.retire(retired);
  w.load(plane).normal_force = 42.5;
  write_walls_vtp(dir / "w.vtp", w, 2.0);
  const std::string text = read_file(dir / "w.vtp");
  EXPECT_NE(text.find("NumberOfPoints=\"5\""), std::string::npos) << text;  // 3 nodes + 2 plane ends
  EXPECT_NE(text.find("NumberOfLines=\"3\""), std::string::npos) << text;
  EXPECT_NE(text.find("NumberOfPolys=\"0\""), std::string::npos) << text;
  EXPECT_EQ(numbers(array_text(text, "piece")), (std::vector<double>{0, 2, 3}));
  EXPECT_EQ(numbers(array_text(text, "group")), (std::vector<double>{1, 2, 3}));
  EXPECT_EQ(numbers(array_text(text, "normal_force")), (std::vector<double>{0, 0, 42.5}));
  EXPECT_EQ(numbers(array_text(text, "connectivity")), (std::vector<double>{0, 1, 2, 0, 3, 4}));
  // The plane is drawn from (2, -1) to (-2, -1): tangent (-n_y, n_x) = (-1, 0).
  const auto pts = numbers(points_text(text));
  ASSERT_EQ(pts.size(), 15u);
  EXPECT_EQ(std::vector<double>(pts.begin() + 9, pts.begin() + 15), (std::vector<double>{2, -1, 0, -2, -1, 0}));
}

TEST(Vtk, WallFile3DListsActiveTrianglesAndPlanesAsPolys) {
  test::TempDir dir;
  Walls<3> w;
  const NodeId a = w.add_node(Vec3{{0, 0, 0}}), b = w.add_node(Vec3{{1, 0, 0}}), c = w.add_node(Vec3{{0, 1, 0}});
  const NodeId d = w.add_node(Vec3{{0, 0, 1}});
  w.add_piece({a, b, c});
  w.add_piece({a, b, d});
  const PieceId retired = w.add_piece({a, c, d});
  Plane<3> platen;
  platen.point = Vec3{{0, 0, 2}};
  platen.normal = Vec3{{0, 0, -1}};
  platen.shape = PlaneShape::Rectangle;
  platen.axis_u = Vec3{{1, 0, 0}};
  platen.half_u = 0.5;
  platen.half_v = 0.25;
  w.add_plane(platen);
  Plane<3> disc = platen;
  disc.shape = PlaneShape::Disc;
  w.add_plane(disc);
  Plane<3> floor;
  floor.normal = Vec3{{0, 0, 1}};
  const PieceId floor_id = w.add_plane(floor);
  w.retire(retired);
  w.retire(floor_id);
  write_walls_vtp(dir / "w.vtp", w, 1.0);
  const std::string text = read_file(dir / "w.vtp");
  EXPECT_NE(text.find("NumberOfPoints=\"40\""), std::string::npos) << text;  // 4 nodes + 4 + 32
  EXPECT_NE(text.find("NumberOfLines=\"0\""), std::string::npos);
  EXPECT_NE(text.find("NumberOfPolys=\"4\""), std::string::npos);
  EXPECT_EQ(numbers(array_text(text, "piece")), (std::vector<double>{0, 1, 3, 4}));
  EXPECT_EQ(numbers(array_text(text, "offsets")), (std::vector<double>{3, 6, 10, 42}));
  // Rectangle corners, anticlockwise seen from below (the particle side): v = n x u = (0, -1, 0).
  const auto pts = numbers(points_text(text));
  ASSERT_EQ(pts.size(), 120u);
  EXPECT_EQ(std::vector<double>(pts.begin() + 12, pts.begin() + 24),
            (std::vector<double>{-0.5, 0.25, 2, 0.5, 0.25, 2, 0.5, -0.25, 2, -0.5, -0.25, 2}));
}

TEST(Vtk, UnboundedPlanesNeedAPositiveHalfSize) {
  test::TempDir dir;
  Walls<3> w;
  Plane<3> floor;
  floor.normal = Vec3{{0, 0, 1}};
  w.add_plane(floor);
  EXPECT_THROW(write_walls_vtp(dir / "w.vtp", w, 0.0), std::invalid_argument);
}

TEST(Vtk, PvdListsEverySnapshotWithItsTime) {
  test::TempDir dir;
  PvdCollection pvd;
  pvd.add(0.0, "particles_000000.vtp");
  pvd.add(2.5e-3, "snap&<1>.vtp");
  pvd.write(dir / "run.pvd");
  const std::string text = read_file(dir / "run.pvd");
  EXPECT_EQ(pvd.size(), 2u);
  EXPECT_NE(text.find("<VTKFile type=\"Collection\""), std::string::npos);
  EXPECT_NE(text.find("<DataSet timestep=\"0\" group=\"\" part=\"0\" file=\"particles_000000.vtp\"/>"),
            std::string::npos)
      << text;
  EXPECT_NE(text.find("timestep=\"0.0025\" group=\"\" part=\"0\" file=\"snap&amp;&lt;1&gt;.vtp\"/>"),
            std::string::npos)
      << text;
}

// Reads the files back with VTK's own XML reader, the one ParaView uses.
TEST(Vtk, VtkReaderLoadsTheParticleAndWallFiles) {
  if (std::system("/usr/bin/python3 -c 'import vtkmodules.vtkIOXML' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "VTK for /usr/bin/python3 is not installed";
  test::TempDir dir;
  write_particles_vtp(dir / "p.vtp", three_disks());
  Walls<3> w;
  Plane<3> disc;
  disc.normal = Vec3{{1, 1, 0}};
  disc.shape = PlaneShape::Disc;
  disc.half_u = 0.5;
  w.add_plane(disc);
  write_walls_vtp(dir / "w.vtp", w, 1.0);
  write_file_atomic(dir / "check.py", R"(import sys
from vtkmodules.vtkIOXML import vtkXMLPolyDataReader
def read(name):
    r = vtkXMLPolyDataReader()
    r.SetFileName(name)
    r.Update()
    return r.GetOutput()
p = read(sys.argv[1])
w = read(sys.argv[2])
with open(sys.argv[3], 'w') as out:
    out.write('%d %d %r %r %d %d\n' % (p.GetNumberOfPoints(), p.GetNumberOfVerts(),
              p.GetPointData().GetArray('radius').GetValue(1),
              p.GetPointData().GetArray('omega').GetComponent(2, 2),
              w.GetNumberOfPoints(), w.GetNumberOfPolys()))
)");
  const std::string cmd = "/usr/bin/python3 '" + (dir / "check.py").string() + "' '" + (dir / "p.vtp").string() +
                          "' '" + (dir / "w.vtp").string() + "' '" + (dir / "out.txt").string() + "'";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::istringstream in(read_file(dir / "out.txt"));
  std::size_t points = 0, verts = 0, wall_points = 0, wall_polys = 0;
  double radius = 0.0, omega_z = 0.0;
  in >> points >> verts >> radius >> omega_z >> wall_points >> wall_polys;
  EXPECT_EQ(points, 3u);
  EXPECT_EQ(verts, 3u);
  EXPECT_EQ(radius, 0.1 + 0.2);
  EXPECT_EQ(omega_z, 3.0);
  EXPECT_EQ(wall_points, 32u);
  EXPECT_EQ(wall_polys, 1u);
}

}  // namespace
}  // namespace flexdem
