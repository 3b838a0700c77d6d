#include "boundary/flexible_chain.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "boundary/rigid_lateral.hpp"

namespace flexdem {

FlexibleChain FlexibleChain::build(Walls<2>& walls, const FlexibleChainSpec& spec, PlatenIds<2> platens,
                                   ServoSettings servo) {
  FlexibleChain b;
  b.servo = servo;
  b.platens = platens;
  b.weights_ = spec.weights;
  const double y0 = walls.plane_of(platens.bottom).point[1];
  const double y1 = walls.plane_of(platens.top).point[1];
  for (int s = 0; s < 2; ++s) {
    Chain& c = b.chains_[s];
    c.side = s == 0 ? -1 : 1;
    const double x = c.side > 0 ? spec.x_right : spec.x_left;
    for (int k = 0; k <= spec.segments; ++k) {
      // equally spaced on the rigid wall line: no overlap jump at replacement
      const double y = y0 + (y1 - y0) * k / spec.segments;
      c.nodes.push_back(walls.add_node(Vec2{{x, y}}));
      c.x_build.push_back(x);
    }
    for (int k = 0; k < spec.segments; ++k)
      c.segments.push_back(walls.add_piece({c.nodes[k], c.nodes[k + 1]}, spec.group, spec.material));
    c.lo = 0;
    c.hi = spec.segments;
    c.seg_velocity.assign(c.segments.size(), 0.0);
    c.seg_normal.assign(c.segments.size(), Vec2{});
    c.seg_length.assign(c.segments.size(), 0.0);
    c.seg_servo.assign(c.segments.size(), ServoState{});
  }
  return b;
}

void FlexibleChain::control(Walls<2>& w, const StepContext& ctx) {
  const double t = servo.thickness;
  const double v_bottom = w.plane_of(platens.bottom).velocity[1];
  const double v_top = w.plane_of(platens.top).velocity[1];
  bool clamped = false;
  for (Chain& c : chains_) {
    // Eq. 6-8: segment servo; Eqs. 10-12: outward normal.
    for (int k = c.lo; k < c.hi; ++k) {
      const Vec2 a = w.node_position(c.nodes[k]), b = w.node_position(c.nodes[k + 1]);
      const Vec2 d = b - a;
      const double l = norm(d);
      // the chain runs bottom to top: its right-hand normal faces out on the right side
      Vec2 n = c.side * Vec2{{d[1] / l, -d[0] / l}};
      if (n[0] * 0.5 * (a[0] + b[0]) < 0.0) {  // Eq. 10: away from the axis
        n = -n;
        ++inverted_pieces;  // a folded segment: counted, reported, never silently kept
      }
      const auto& load = w.load(c.segments[k]);
      const auto out = servo_velocity<2>(servo, load.normal_force / (l * t), l * t, load.kn_sum, ctx.dt,
                                        &c.seg_servo[k]);
      c.seg_velocity[k] = out.velocity;
      c.seg_normal[k] = n;
      c.seg_length[k] = l;
      clamped = clamped || out.clamped;
    }
    // Eq. 9: interior nodes from their two segments.
    for (int k = c.lo + 1; k < c.hi; ++k) {
      double w0 = 0.5, w1 = 0.5;
      if (weights_ == NodeWeights::Length) {
        const double l0 = c.seg_length[k - 1], l1 = c.seg_length[k];
        w0 = l0 / (l0 + l1);
        w1 = l1 / (l0 + l1);
      }
      w.node_velocity(c.nodes[k]) =
          w0 * c.seg_velocity[k - 1] * c.seg_normal[k - 1] + w1 * c.seg_velocity[k] * c.seg_normal[k];
    }
    // Eq. 13: vertices follow their platen, plus the horizontal part of their one segment.
    const Vec2 vb = c.seg_velocity[c.lo] * c.seg_normal[c.lo];
    const Vec2 vt = c.seg_velocity[c.hi - 1] * c.seg_normal[c.hi - 1];
    w.node_velocity(c.nodes[c.lo]) = Vec2{{vb[0], v_bottom}};
    w.node_velocity(c.nodes[c.hi]) = Vec2{{vt[0], v_top}};
  }
  clamped_steps += clamped ? 1 : 0;
}

void FlexibleChain::after_move(Walls<2>& w, const StepContext& ctx) {
  const double y_bottom = w.plane_of(platens.bottom).point[1];
  const double y_top = w.plane_of(platens.top).point[1];
  auto snap = [&](NodeId n, double y) { w.set_node_position(n, Vec2{{w.node_position(n)[0], y}}); };
  for (Chain& c : chains_) {
    // Fig. 4: an interior node at or past a platen becomes the new vertex; if several
    // crossed, the one nearest mid-height; the segments beyond it are retired.
    int promote = -1;
    for (int k = c.lo + 1; k < c.hi - 1; ++k)
      if (w.node_position(c.nodes[k])[1] <= y_bottom) promote = k;
    if (promote > 0) {
      for (int k = c.lo; k < promote; ++k) w.retire(c.segments[k]);
      events.push_back(fmt::format("step {}: {} chain, bottom vertex node {} -> node {} ({} segment(s) retired)",
                                   ctx.index, c.side > 0 ? "right" : "left", c.nodes[c.lo], c.nodes[promote],
                                   promote - c.lo));
      eliminated_nodes += static_cast<std::uint64_t>(promote - c.lo);
      c.lo = promote;
    }
    promote = -1;
    for (int k = c.hi - 1; k > c.lo + 1; --k)
      if (w.node_position(c.nodes[k])[1] >= y_top) promote = k;
    if (promote > 0) {
      for (int k = promote; k < c.hi; ++k) w.retire(c.segments[k]);
      events.push_back(fmt::format("step {}: {} chain, top vertex node {} -> node {} ({} segment(s) retired)",
                                   ctx.index, c.side > 0 ? "right" : "left", c.nodes[c.hi], c.nodes[promote],
                                   c.hi - promote));
      eliminated_nodes += static_cast<std::uint64_t>(c.hi - promote);
      c.hi = promote;
    }
    // The vertices' axial coordinate is reset to their platen every step.
    snap(c.nodes[c.lo], y_bottom);
    snap(c.nodes[c.hi], y_top);
  }
}

double FlexibleChain::area(const Walls<2>& w) const {
  double l = 0.0;
  for (const Chain& c : chains_)
    for (int k = c.lo; k < c.hi; ++k) l += norm(w.node_position(c.nodes[k + 1]) - w.node_position(c.nodes[k]));
  return l * servo.thickness;
}

double FlexibleChain::pressure(const Walls<2>& w) const {
  double f = 0.0;
  for (const Chain& c : chains_)
    for (int k = c.lo; k < c.hi; ++k) f += w.load(c.segments[k]).normal_force;
  const double a = area(w);
  return a > 0.0 ? f / a : 0.0;
}

std::vector<PiecePressure> FlexibleChain::pieces(const Walls<2>& w, const ContactSystem<2>&,
                                                 const ParticleStore<2>&) const {
  std::vector<PiecePressure> out;
  for (const Chain& c : chains_)
    for (int k = c.lo; k < c.hi; ++k) {
      const Vec2 a = w.node_position(c.nodes[k]), b = w.node_position(c.nodes[k + 1]);
      const auto& load = w.load(c.segments[k]);
      out.push_back(PiecePressure{.piece = static_cast<std::uint32_t>(k),
                                  .z_center = 0.5 * (a[1] + b[1]),
                                  .pressure = load.normal_force / (norm(b - a) * servo.thickness),
                                  .in_contact = load.kn_sum > 0.0,
                                  .side = c.side});
    }
  return out;
}

std::vector<Vec2> FlexibleChain::polygon(const Walls<2>& w) const {
  std::vector<Vec2> poly;
  const Chain& right = chains_[1];
  const Chain& left = chains_[0];
  for (int k = right.lo; k <= right.hi; ++k) poly.push_back(w.node_position(right.nodes[k]));
  for (int k = left.hi; k >= left.lo; --k) poly.push_back(w.node_position(left.nodes[k]));
  return poly;
}

double FlexibleChain::enclosed_volume(const Walls<2>& w) const {
  const auto poly = polygon(w);
  double a = 0.0;  // shoelace, anticlockwise positive
  for (std::size_t i = 0; i < poly.size(); ++i) {
    const Vec2& p = poly[i];
    const Vec2& q = poly[(i + 1) % poly.size()];
    a += p[0] * q[1] - q[0] * p[1];
  }
  return 0.5 * a * servo.thickness;
}

bool FlexibleChain::contains(const Walls<2>& w, const Vec2& x) const {
  const auto poly = polygon(w);
  bool inside = false;  // even-odd ray casting along +x
  for (std::size_t i = 0, j = poly.size() - 1; i < poly.size(); j = i++) {
    const Vec2& a = poly[i];
    const Vec2& b = poly[j];
    if ((a[1] > x[1]) != (b[1] > x[1]) && x[0] < (b[0] - a[0]) * (x[1] - a[1]) / (b[1] - a[1]) + a[0])
      inside = !inside;
  }
  return inside;
}

std::vector<std::pair<double, double>> FlexibleChain::profile(const Walls<2>& w) const {
  std::vector<std::pair<double, double>> out;
  const Chain& c = chains_[1];
  for (int k = c.lo; k <= c.hi; ++k) out.push_back({w.node_position(c.nodes[k])[1], w.node_position(c.nodes[k])[0]});
  return out;
}

double FlexibleChain::bulge(const Walls<2>& w) const {
  double lo = 1e300, hi = -1e300;
  for (const Chain& c : chains_)
    for (int k = c.lo; k <= c.hi; ++k) {
      const double d = c.side * (w.node_position(c.nodes[k])[0] - c.x_build[k]);
      lo = std::min(lo, d);
      hi = std::max(hi, d);
    }
  return hi - lo;
}

int FlexibleChain::active_segments() const {
  return (chains_[0].hi - chains_[0].lo) + (chains_[1].hi - chains_[1].lo);
}

}  // namespace flexdem
