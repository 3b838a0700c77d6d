#pragma once
// Particle packings (specimens) as files.
//
// The flexdem format is a plain CSV, header "x,y,r" (2D) or "x,y,z,r" (3D),
// one particle per row, SI units [m], doubles written with 17 significant
// digits so a packing read back is bit-identical. The LAMMPS data file lets
// the same specimen run in LAMMPS or LIGGGHTS for cross-checks.
#include <filesystem>
#include <vector>

#include "core/vec.hpp"
#include "particles/particle_store.hpp"

namespace flexdem {

template <int Dim>
struct PackingRow {
  Vec<Dim> x;     // [m] centre
  double r = 0;   // [m] radius
};

/// Local particles only (ghosts are images, not part of the specimen). Atomic.
template <int Dim>
void write_packing(const std::filesystem::path& path, const ParticleStore<Dim>& store);

/// InputError (with file and line) on a wrong header, e.g. a 2D file given to
/// the 3D reader, a non-number, a non-finite value or a radius <= 0.
template <int Dim>
std::vector<PackingRow<Dim>> read_packing(const std::filesystem::path& path);

/// LAMMPS `atom_style sphere` data file of the local particles, for
/// `read_data` in LAMMPS or LIGGGHTS. Atoms lines: id type diameter density x y z.
/// - id = flexdem id + 1 (LAMMPS ids start at 1); type = material + 1.
/// - 2D: z = 0 and a z box of -0.5..0.5 (use `dimension 2`). LAMMPS derives the
///   mass of a 2D particle as a sphere's, so the density written is the one that
///   gives the sphere the mass of flexdem's unit-thickness disk: 3 density / (4 r).
/// `density` [kg/m^3]; throws std::invalid_argument on an empty box, density <= 0
/// or a centre outside [lo, hi] (read_data would silently drop it).
template <int Dim>
void write_lammps_data(const std::filesystem::path& path, const ParticleStore<Dim>& store, const Vec<Dim>& lo,
                       const Vec<Dim>& hi, double density);

}  // namespace flexdem
