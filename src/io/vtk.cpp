#include "io/vtk.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <stdexcept>
#include <string_view>
#include <type_traits>

#include "io/atomic_file.hpp"

namespace flexdem {

namespace {

using Buffer = fmt::memory_buffer;
using P3 = std::array<double, 3>;

std::string xml_escape(std::string_view s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += ch;
    }
  }
  return out;
}

template <int D>
P3 to3(const Vec<D>& v) {
  P3 p{};
  for (int d = 0; d < D; ++d) p[d] = v[d];
  return p;
}
// 2D spin is about z.
P3 rot3(const Vec<1>& w) { return {0.0, 0.0, w[0]}; }
P3 rot3(const Vec3& w) { return {w[0], w[1], w[2]}; }

/// One DataArray; `value(i)` gives tuple i as a number or a P3.
template <class F>
void data_array(Buffer& b, std::string_view type, std::string_view name, std::size_t n, F&& value) {
  using T = std::decay_t<decltype(value(std::size_t{0}))>;
  constexpr int comps = std::is_same_v<T, P3> ? 3 : 1;
  const auto o = std::back_inserter(b);
  fmt::format_to(o, "        <DataArray type=\"{}\"", type);
  if (!name.empty()) fmt::format_to(o, " Name=\"{}\"", xml_escape(name));
  fmt::format_to(o, " NumberOfComponents=\"{}\" format=\"ascii\">\n", comps);
  for (std::size_t i = 0; i < n; ++i) {
    const T v = value(i);
    if constexpr (comps == 3) fmt::format_to(o, "{} {} {}\n", v[0], v[1], v[2]);
    else fmt::format_to(o, "{}\n", v);
  }
  fmt::format_to(o, "        </DataArray>\n");
}

/// Cell block (Verts, Lines or Polys) from per-cell point lists.
void cells(Buffer& b, std::string_view tag, const std::vector<std::vector<std::int64_t>>& cell_points) {
  const auto o = std::back_inserter(b);
  fmt::format_to(o, "      <{}>\n", tag);
  fmt::format_to(o, "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
  for (const auto& c : cell_points) fmt::format_to(o, "{}\n", fmt::join(c, " "));
  fmt::format_to(o, "        </DataArray>\n");
  fmt::format_to(o, "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
  std::int64_t end = 0;
  for (const auto& c : cell_points) fmt::format_to(o, "{}\n", end += static_cast<std::int64_t>(c.size()));
  fmt::format_to(o, "        </DataArray>\n");
  fmt::format_to(o, "      </{}>\n", tag);
}

void file_begin(Buffer& b) {
  fmt::format_to(std::back_inserter(b),
                 "<?xml version=\"1.0\"?>\n"
                 "<VTKFile type=\"PolyData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n"
                 "  <PolyData>\n");
}
void file_end(Buffer& b) { fmt::format_to(std::back_inserter(b), "    </Piece>\n  </PolyData>\n</VTKFile>\n"); }

void points(Buffer& b, const std::vector<P3>& pts) {
  fmt::format_to(std::back_inserter(b), "      <Points>\n");
  data_array(b, "Float64", "", pts.size(), [&](std::size_t i) { return pts[i]; });
  fmt::format_to(std::back_inserter(b), "      </Points>\n");
}

/// Unit vectors u, v with (u, v, n) right-handed: polygons u -> v turn anticlockwise seen along -n.
/// u follows `hint` (a Rectangle's axis_u) when it has an in-plane part.
std::pair<Vec3, Vec3> plane_axes(const Vec3& n, const Vec3& hint) {
  Vec3 u = tangential(hint, n);
  if (norm(u) < 1e-12) {
    // Any in-plane direction: the coordinate axis least aligned with n.
    int k = 0;
    for (int d = 1; d < 3; ++d) k = std::abs(n[d]) < std::abs(n[k]) ? d : k;
    Vec3 e{};
    e[k] = 1.0;
    u = tangential(e, n);
  }
  u = u / norm(u);
  return {u, cross(n, u)};
}

}  // namespace

template <int Dim>
void write_particles_vtp(const std::filesystem::path& path, const ParticleStore<Dim>& s,
                         std::span<const ScalarArray> extra) {
  const std::size_t n = s.n_local;
  for (const auto& [name, values] : extra)
    if (values.size() != n)
      throw std::invalid_argument(
          fmt::format("particle array '{}' has {} values for {} particles", name, values.size(), n));

  Buffer b;
  file_begin(b);
  fmt::format_to(std::back_inserter(b),
                 "    <Piece NumberOfPoints=\"{0}\" NumberOfVerts=\"{0}\" NumberOfLines=\"0\" NumberOfStrips=\"0\" "
                 "NumberOfPolys=\"0\">\n"
                 "      <PointData Scalars=\"radius\" Vectors=\"velocity\">\n",
                 n);
  data_array(b, "Int64", "id", n, [&](std::size_t i) { return static_cast<std::int64_t>(s.id[i]); });
  data_array(b, "Float64", "radius", n, [&](std::size_t i) { return s.radius[i]; });
  data_array(b, "Float64", "velocity", n, [&](std::size_t i) { return to3(s.velocity[i]); });
  data_array(b, "Float64", "omega", n, [&](std::size_t i) { return rot3(s.omega[i]); });
  data_array(b, "Float64", "rotation", n, [&](std::size_t i) { return rot3(s.rotation[i]); });
  data_array(b, "Float64", "displacement", n, [&](std::size_t i) { return to3(s.position[i] - s.reference[i]); });
  for (const auto& [name, values] : extra)
    data_array(b, "Float64", name, n, [&](std::size_t i) { return values[i]; });
  fmt::format_to(std::back_inserter(b), "      </PointData>\n");

  std::vector<P3> pts(n);
  std::vector<std::vector<std::int64_t>> verts(n);
  for (std::size_t i = 0; i < n; ++i) {
    pts[i] = to3(s.position[i]);
    verts[i] = {static_cast<std::int64_t>(i)};
  }
  points(b, pts);
  cells(b, "Verts", verts);
  file_end(b);
  write_file_atomic(path, std::string_view(b.data(), b.size()));
}

template <int Dim>
void write_walls_vtp(const std::filesystem::path& path, const Walls<Dim>& walls, double plane_half_size) {
  std::vector<P3> pts;
  std::vector<P3> vel;
  for (std::size_t k = 0; k < walls.node_count(); ++k) {
    pts.push_back(to3(walls.node_position(static_cast<NodeId>(k))));
    vel.push_back(to3(walls.node_velocity(static_cast<NodeId>(k))));
  }
  std::vector<std::vector<std::int64_t>> cell_points;
  std::vector<PieceId> cell_piece;
  // A cylinder is drawn as a band of quads (2D: its two lines) between the lowest and highest
  // plane (the platens), or +-plane_half_size without planes.
  double z_lo = 1e300, z_hi = -1e300;
  for (std::size_t k = 0; k < walls.piece_count(); ++k)
    if (walls.piece(static_cast<PieceId>(k)).kind == PieceKind::Plane) {
      const double z = walls.plane_of(static_cast<PieceId>(k)).point[Dim - 1];
      z_lo = std::min(z_lo, z);
      z_hi = std::max(z_hi, z);
    }
  if (z_lo >= z_hi) {
    z_lo = -plane_half_size;
    z_hi = plane_half_size;
  }
  auto add_point = [&](const Vec<Dim>& x, const Vec<Dim>& v) {
    pts.push_back(to3(x));
    vel.push_back(to3(v));
    return static_cast<std::int64_t>(pts.size() - 1);
  };
  for (std::size_t k = 0; k < walls.piece_count(); ++k) {
    const auto p = static_cast<PieceId>(k);
    const Piece<Dim>& pc = walls.piece(p);
    if (!pc.active) continue;
    std::vector<std::int64_t> c;
    if (pc.kind == PieceKind::Cylinder) {
      const Cylinder& cyl = walls.cylinder_of(p);
      constexpr int kSides = Dim == 2 ? 2 : 32;
      for (int j = 0; j < kSides; ++j) {
        std::vector<std::int64_t> quad;
        for (int q = 0; q < (Dim == 2 ? 1 : 2); ++q) {
          const double a = 2.0 * kPi * (j + q) / kSides;
          Vec<Dim> dir{};
          dir[0] = std::cos(a);
          if constexpr (Dim == 3) dir[1] = std::sin(a);
          for (double z : {z_lo, z_hi}) {
            Vec<Dim> x = cyl.radius * dir;
            x[Dim - 1] = z;
            quad.push_back(add_point(x, cyl.radial_velocity * dir));
          }
        }
        if constexpr (Dim == 3) std::swap(quad[2], quad[3]);  // (lo0, hi0, hi1, lo1) around the quad
        cell_points.push_back(std::move(quad));
        cell_piece.push_back(p);
      }
      continue;
    }
    if (pc.kind != PieceKind::Plane) {
      for (int j = 0; j < Dim; ++j) c.push_back(pc.nodes[j]);
    } else {
      const Plane<Dim>& pl = walls.plane_of(p);
      const bool bounded = pl.shape != PlaneShape::Unbounded;
      if (!bounded && !(plane_half_size > 0.0))
        throw std::invalid_argument(
            fmt::format("walls file '{}': plane_half_size = {} must be > 0 to draw unbounded plane {}",
                        path.string(), plane_half_size, p));
      std::vector<Vec<Dim>> corners;
      if constexpr (Dim == 2) {
        Vec2 u = tangential(pl.axis_u, pl.normal);
        if (pl.shape != PlaneShape::Rectangle || norm(u) < 1e-12) u = Vec2{{-pl.normal[1], pl.normal[0]}};
        u = u / norm(u);
        const double h = bounded ? pl.half_u : plane_half_size;
        corners = {pl.point - h * u, pl.point + h * u};
      } else {
        const auto [u, v] = plane_axes(pl.normal, pl.shape == PlaneShape::Rectangle ? pl.axis_u : Vec3{});
        if (pl.shape == PlaneShape::Disc) {
          constexpr int kSides = 32;
          for (int j = 0; j < kSides; ++j) {
            const double a = 2.0 * kPi * j / kSides;
            corners.push_back(pl.point + pl.half_u * (std::cos(a) * u + std::sin(a) * v));
          }
        } else {
          const double hu = bounded ? pl.half_u : plane_half_size;
          const double hv = bounded ? pl.half_v : plane_half_size;
          for (const auto& [su, sv] : {std::pair{-1, -1}, {1, -1}, {1, 1}, {-1, 1}})
            corners.push_back(pl.point + (su * hu) * u + (sv * hv) * v);
        }
      }
      for (const auto& x : corners) {
        c.push_back(static_cast<std::int64_t>(pts.size()));
        pts.push_back(to3(x));
        vel.push_back(to3(pl.velocity));
      }
    }
    cell_points.push_back(std::move(c));
    cell_piece.push_back(p);
  }

  const std::size_t nc = cell_points.size();
  Buffer b;
  file_begin(b);
  fmt::format_to(std::back_inserter(b),
                 "    <Piece NumberOfPoints=\"{}\" NumberOfVerts=\"0\" NumberOfLines=\"{}\" NumberOfStrips=\"0\" "
                 "NumberOfPolys=\"{}\">\n",
                 pts.size(), Dim == 2 ? nc : 0, Dim == 3 ? nc : 0);
  fmt::format_to(std::back_inserter(b), "      <PointData Vectors=\"velocity\">\n");
  data_array(b, "Float64", "velocity", vel.size(), [&](std::size_t i) { return vel[i]; });
  fmt::format_to(std::back_inserter(b), "      </PointData>\n      <CellData Scalars=\"normal_force\">\n");
  data_array(b, "Int64", "piece", nc, [&](std::size_t i) { return static_cast<std::int64_t>(cell_piece[i]); });
  data_array(b, "Int32", "group", nc, [&](std::size_t i) { return static_cast<int>(walls.piece(cell_piece[i]).group); });
  data_array(b, "Float64", "normal_force", nc, [&](std::size_t i) { return walls.load(cell_piece[i]).normal_force; });
  data_array(b, "Float64", "force", nc, [&](std::size_t i) { return to3(walls.load(cell_piece[i]).force); });
  fmt::format_to(std::back_inserter(b), "      </CellData>\n");
  points(b, pts);
  cells(b, Dim == 2 ? "Lines" : "Polys", cell_points);
  file_end(b);
  write_file_atomic(path, std::string_view(b.data(), b.size()));
}

void PvdCollection::add(double time, const std::string& relative_file) { entries_.emplace_back(time, relative_file); }

std::string PvdCollection::str() const {
  Buffer b;
  const auto o = std::back_inserter(b);
  fmt::format_to(o,
                 "<?xml version=\"1.0\"?>\n"
                 "<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n"
                 "  <Collection>\n");
  for (const auto& [t, file] : entries_)
    fmt::format_to(o, "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{}\"/>\n", t, xml_escape(file));
  fmt::format_to(o, "  </Collection>\n</VTKFile>\n");
  return fmt::to_string(b);
}

void PvdCollection::write(const std::filesystem::path& path) const { write_file_atomic(path, str()); }

template void write_particles_vtp<2>(const std::filesystem::path&, const ParticleStore<2>&,
                                     std::span<const ScalarArray>);
template void write_particles_vtp<3>(const std::filesystem::path&, const ParticleStore<3>&,
                                     std::span<const ScalarArray>);
template void write_walls_vtp<2>(const std::filesystem::path&, const Walls<2>&, double);
template void write_walls_vtp<3>(const std::filesystem::path&, const Walls<3>&, double);

}  // namespace flexdem
