#include "lab/config_schema.hpp"

#include <fmt/format.h>

#include <array>
#include <cmath>

namespace flexdem {

namespace {

ContactParams read_contact(ConfigReader& cfg, const std::string& table, const ContactParams& def) {
  static constexpr std::array<std::string_view, 2> kLaws{"linear", "rrlinear"};
  ContactParams p = def;
  const std::string law = cfg.get_string(table + ".law", std::string(law_name(def.law)), kLaws);
  p.law = find_law(law)->kind;
  p.kn = cfg.get_double(table + ".kn", def.kn, Range::positive(), "N/m");
  p.ks = cfg.get_double(table + ".ks", def.ks, Range::non_negative(), "N/m");
  p.friction = cfg.get_double(table + ".friction", def.friction, Range::non_negative());
  p.rolling_friction = cfg.get_double(table + ".rolling_friction", def.rolling_friction, Range::non_negative());
  p.normal_damping = cfg.get_double(table + ".normal_damping", def.normal_damping, Range{0.0, 1.0, false, true},
                                    "of critical");
  return p;
}

std::uint64_t steps(ConfigReader& cfg, std::string_view key, std::int64_t def, Range r) {
  return static_cast<std::uint64_t>(cfg.get_int(key, def, r, "steps"));
}

}  // namespace

double min_porosity(int dimension, double radius_ratio) {
  // Random close packing of a uniform radius distribution: about 0.14 (disks) / 0.34 (spheres)
  // for equal radii, falling with the ratio (0.12 / 0.30 at ratio 2, the presets).
  const double p = dimension == 2 ? 0.10 + 0.04 / radius_ratio : 0.26 + 0.08 / radius_ratio;
  return std::round(p * 1000.0) / 1000.0;
}

CompressionSpec read_compression_spec(ConfigReader& cfg) {
  CompressionSpec s;
  s.dimension = static_cast<int>(cfg.get_int("run.dimension", 2, Range::closed(2, 3)));
  const bool two = s.dimension == 2;
  s.dt = cfg.get_double("run.dt", 0.0, Range::non_negative(), "s");
  s.dt_safety = cfg.get_double("run.dt_safety", s.dt_safety, Range{0.0, 1.0, true, false}, "of the stable step");
  s.seed = static_cast<std::uint64_t>(cfg.get_int("run.seed", 1, Range::non_negative()));
  s.output_every = steps(cfg, "run.output_every", 500, Range::at_least(1));
  s.snapshot_every = cfg.get_double("run.snapshot_every", 0.01, Range::non_negative(), "of axial strain");
  s.vtk = cfg.get_bool("run.vtk", true);
  s.checkpoint_seconds = cfg.get_double("run.checkpoint_seconds", 120.0, Range::non_negative(), "s");
  s.checkpoint_steps = steps(cfg, "run.checkpoint_steps", 0, Range::non_negative());
  s.stop_after_steps = steps(cfg, "run.stop_after_steps", 0, Range::non_negative());
  s.skin_fraction = cfg.get_double("run.skin_fraction", s.skin_fraction, Range{0.0, 2.0, true, false}, "of rmin");
  s.own_skin_factor = cfg.get_double("run.own_skin_factor", s.own_skin_factor, Range::closed(0.0, 10.0),
                                     "of a particle's or node's last displacement");
  s.patch_lists = cfg.get_bool("run.patch_lists", s.patch_lists);

  s.count = static_cast<std::size_t>(cfg.get_int("specimen.count", two ? 1000 : 3000, Range::at_least(2), "particles"));
  s.radius_ratio = cfg.get_double("specimen.radius_ratio", 2.0, Range::closed(1.0, 10.0));
  // Below random close packing radius expansion cannot reach the target without huge overlaps.
  s.porosity = cfg.get_double("specimen.porosity", two ? 0.16 : 0.36, Range{0.0, 0.95, true, true});
  const double min_phi = min_porosity(s.dimension, s.radius_ratio);
  if (s.porosity < min_phi)
    throw InputError(fmt::format("config error: specimen.porosity = {} is impossible with specimen.radius_ratio = {} "
                                 "in {}D (below random close packing): must be >= {} and < 0.95",
                                 s.porosity, s.radius_ratio, s.dimension, min_phi));
  s.height = cfg.get_double("specimen.height", two ? 0.1 : 100.0, Range::positive(), "m");
  s.width = cfg.get_double("specimen.width", two ? 0.05 : 50.0, Range::positive(), "m");
  s.initial_radius_fraction = cfg.get_double("specimen.initial_radius_fraction", two ? 0.7 : 0.75,
                                             Range{0.0, 1.0, true, false}, "of the final radius");
  s.prep_friction = cfg.get_double("specimen.prep_friction", 0.0, Range::non_negative());
  s.expansion_steps = steps(cfg, "specimen.expansion_steps", 4000, Range::at_least(1));
  s.specimen_in = cfg.get_string("specimen.file", "");

  s.density = cfg.get_double("material.density", 2650.0, Range::positive(), "kg/m^3");
  s.density_scaling = cfg.get_double("material.density_scaling", 1.0, Range::positive());
  s.local_damping = cfg.get_double("material.local_damping", 0.7, Range{0.0, 1.0, false, true});
  s.particle = read_contact(cfg, "contact.particle", s.particle);
  s.wall = read_contact(cfg, "contact.wall", s.wall);

  s.sigma3 = cfg.get_double("servo.sigma3", 2e5, Range::positive(), "Pa");
  s.relaxation = cfg.get_double("servo.relaxation", 0.5, Range{0.0, 1.0, true, true});
  s.clamp = cfg.get_bool("servo.clamp", true);
  s.integral = cfg.get_double("servo.integral", 0.0, Range::closed(0.0, 0.1), "per step");
  s.tolerance = cfg.get_double("servo.tolerance", 0.005, Range{0.0, 1.0, true, false}, "of sigma3");
  s.unbalanced_max = cfg.get_double("servo.unbalanced_max", 5e-3, Range::positive());
  s.max_consolidation_steps = steps(cfg, "servo.max_consolidation_steps", 400000, Range::at_least(1));
  s.check_every = steps(cfg, "servo.check_every", 200, Range::at_least(1));
  s.reequilibrate_steps = steps(cfg, "servo.reequilibrate_steps", 20000, Range::non_negative());

  static constexpr std::array<std::string_view, 2> k2D{"rigid", "flexible"};
  static constexpr std::array<std::string_view, 3> k3D{"rigid", "wra", "wsa"};
  const std::string b = two ? cfg.get_string("test.boundary", "flexible", k2D)
                            : cfg.get_string("test.boundary", "wra", k3D);
  s.boundary = b == "rigid" ? BoundaryKind::Rigid
               : b == "flexible" ? BoundaryKind::Flexible
               : b == "wra" ? BoundaryKind::Wra
                            : BoundaryKind::Wsa;
  s.layers = static_cast<int>(cfg.get_int("test.layers", 15, Range::closed(1, 1000), "segments or rings"));
  s.nodes_per_ring = static_cast<int>(cfg.get_int("test.nodes_per_ring", 30, Range::closed(6, 1000), "nodes"));
  static constexpr std::array<std::string_view, 2> kWeights{"constant", "length"};
  s.weights = cfg.get_string("test.weights", "constant", kWeights) == "length" ? NodeWeights::Length
                                                                                : NodeWeights::Constant;
  s.wsa_stabilised = cfg.get_bool("test.wsa_stabilised", true);
  s.wsa_overlap_guard = cfg.get_double("test.wsa_overlap_guard", 1.0, Range::closed(0.0, 2.0),
                                       "of the particle radius, 0 = off");
  s.wsa_node_offset = cfg.get_double("test.wsa_node_offset", 1.0, Range::closed(0.0, 10.0), "of d50, 0 = off");
  s.strain_rate = cfg.get_double("test.strain_rate", 0.0, Range::non_negative(), "1/s");
  s.inertial_number = cfg.get_double("test.inertial_number", 1e-4, Range{0.0, 1e-2, true, false});
  s.target_strain = cfg.get_double("test.target_strain", two ? 0.1 : 0.15, Range{0.0, 0.5, true, false});

  s.stability_every = steps(cfg, "stability.check_every", 100, Range::at_least(1));
  s.max_overlap = cfg.get_double("stability.max_overlap", 1.0, Range{0.0, 10.0, true, false}, "of the smaller radius");
  s.max_wall_overlap = cfg.get_double("stability.max_wall_overlap", 4.0, Range{0.0, 10.0, true, false}, "of the radius");
  s.speed_factor = cfg.get_double("stability.speed_factor", 20.0, Range::at_least(1.0), "x sqrt(sigma3 / rho)");
  s.servo_error = cfg.get_double("stability.servo_error", 0.5, Range{0.0, 10.0, true, false}, "of sigma3");
  s.servo_checks = static_cast<std::uint64_t>(cfg.get_int("stability.servo_checks", 10, Range::at_least(1), "records"));
  cfg.declare("study");  // sweeps (flexdem study) read it themselves
  return s;
}

}  // namespace flexdem
