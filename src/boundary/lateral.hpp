#pragma once
// The lateral boundary of a biaxial (2D) or triaxial (3D) specimen: rigid
// servo walls, the 2D segment chain, or the 3D triangle mesh (WRA / WSA).
//
// Axes (SPEC section 4): the axial direction is the last coordinate (y in 2D,
// z in 3D); the specimen axis passes through the origin. The platens are two
// planes owned by the lab protocol; a lateral boundary reads their position
// and velocity (its vertices ride on them) through their piece ids.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <string_view>
#include <vector>

#include "boundary/controller.hpp"
#include "boundary/servo.hpp"
#include "contact/contact_system.hpp"
#include "contact/walls.hpp"

namespace flexdem {

/// Pressure on one piece of the lateral boundary (segment, ring, triangle or rigid bin).
struct PiecePressure {
  std::uint32_t piece = 0;   // stable index within this boundary
  double z_center = 0.0;     // [m] axial coordinate of the piece centre
  double pressure = 0.0;     // [Pa] normal force / area
  bool in_contact = false;   // pieces without contact are excluded from Table 2 statistics
  int side = 0;              // 2D: -1 left, +1 right; 3D: 0
};

/// How a node combines the servo velocities of the pieces around it.
enum class NodeWeights : unsigned char {
  Constant,       // paper: 1/2 per segment (2D, Eq. 9), 1/6 and 1/3 per triangle (3D, Eqs. 20, 23)
  Length,         // Eq. 24: proportional to the current segment lengths / triangle areas
  Area = Length
};

/// Which of `sectors` equal sectors of angle about the axis holds the horizontal direction
/// (x, y): sector s spans [-pi + 2 pi s / sectors, -pi + 2 pi (s + 1) / sectors).
inline std::size_t sector_of(double x, double y, std::size_t sectors) {
  const double t = (std::atan2(y, x) + kPi) * (static_cast<double>(sectors) / (2.0 * kPi));
  return std::min(sectors - 1, static_cast<std::size_t>(std::max(0.0, t)));
}

template <int Dim>
struct PlatenIds {
  PieceId bottom = 0;  // inward normal +axial
  PieceId top = 0;     // inward normal -axial
};

template <int Dim>
class LateralBoundary : public WallController<Dim> {
 public:
  using V = Vec<Dim>;

  virtual std::string_view kind() const = 0;
  /// sigma3: total normal force on the lateral boundary / its total area [Pa].
  virtual double pressure(const Walls<Dim>& w) const = 0;
  /// Total lateral area [m^2] (2D: length times the unit thickness).
  virtual double area(const Walls<Dim>& w) const = 0;
  /// One entry per piece (rigid: 15 axial bins from the contact points).
  virtual std::vector<PiecePressure> pieces(const Walls<Dim>& w, const ContactSystem<Dim>& c,
                                            const ParticleStore<Dim>& p) const = 0;
  /// Volume (2D: area times the thickness) enclosed by the boundary and the platens [m^3].
  virtual double enclosed_volume(const Walls<Dim>& w) const = 0;
  /// True when x lies inside the boundary (axially between the platens is checked by the caller).
  virtual bool contains(const Walls<Dim>& w, const V& x) const = 0;
  /// A horizontal distance from the axis within which every point axially strictly between the
  /// platens is inside (contains() need not be asked); 0 when the boundary gives none.
  virtual double inner_radius(const Walls<Dim>& /*w*/) const { return 0.0; }
  /// The same by height and angle: bins[b * sectors + s] is such a distance for the points
  /// with axial coordinate in bin b of [z0, z1] (equal bins) and angle in sector s (see
  /// sector_of). Default: inner_radius() in every bin.
  virtual void inner_radii(const Walls<Dim>& w, double /*z0*/, double /*z1*/, std::span<double> bins,
                           std::size_t /*sectors*/ = 1) const {
    std::fill(bins.begin(), bins.end(), inner_radius(w));
  }
  /// Horizontal distance of the boundary from the axis at its nodes / bins, for the
  /// bulge measure and the boundary shape plots: (axial coordinate, radius or x) pairs.
  virtual std::vector<std::pair<double, double>> profile(const Walls<Dim>& w) const = 0;
  /// Pieces folded over their neighbours (the boundary no longer a simple surface); 0 for
  /// boundaries that cannot fold.
  virtual std::size_t folded_pieces(const Walls<Dim>& /*w*/) const { return 0; }

  ServoSettings servo;  // target sigma3, alpha_r, d50, kn_wall
  PlatenIds<Dim> platens;
  std::uint64_t clamped_steps = 0;  // steps on which some piece hit the velocity clamp
};

}  // namespace flexdem
