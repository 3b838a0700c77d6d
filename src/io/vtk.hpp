#pragma once
// ParaView output: XML VTK PolyData (.vtp, ASCII) and .pvd time series.
//
// Numbers are written as the shortest text that reads back to the same double,
// so nothing is lost and files stay as small as ASCII allows. 2D runs are
// written in the z = 0 plane; 2D spins become (0, 0, w).
#include <cstddef>
#include <filesystem>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include "contact/walls.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {

/// A named per-particle scalar for the particle file (e.g. contact count), one value per local particle.
using ScalarArray = std::pair<std::string, std::vector<double>>;

/// Local particles as vertices. PointData: id (Int64), radius, velocity,
/// omega, rotation, displacement (position - reference), then `extra`.
/// Throws std::invalid_argument if an extra array's length is not n_local.
template <int Dim>
void write_particles_vtp(const std::filesystem::path& path, const ParticleStore<Dim>& store,
                         std::span<const ScalarArray> extra = {});

/// Active wall pieces: 2D as Lines, 3D as Polys. Points are the wall nodes,
/// then the corners drawn for each plane: unbounded planes as a line (2D) or
/// square (3D) of half size `plane_half_size` [m] around the plane point,
/// Rectangle planes with their half_u/half_v, Disc planes as a 32-gon
/// (2D: a line of half length half_u). Polygons turn anticlockwise seen from
/// the particle side. CellData: piece, group, normal_force [N], force [N].
/// PointData: velocity [m/s]. Retired pieces are left out.
template <int Dim>
void write_walls_vtp(const std::filesystem::path& path, const Walls<Dim>& walls, double plane_half_size);

/// A .pvd file listing the snapshots of one series (one file per time), so
/// ParaView opens the whole run as one time-dependent source.
class PvdCollection {
 public:
  /// `relative_file`: path of the snapshot relative to the folder of the .pvd.
  void add(double time, const std::string& relative_file);
  std::size_t size() const { return entries_.size(); }
  std::string str() const;
  /// Atomic: rewriting after every snapshot keeps a readable .pvd during the run.
  void write(const std::filesystem::path& path) const;

 private:
  std::vector<std::pair<double, std::string>> entries_;  // (time [s], file)
};

}  // namespace flexdem
