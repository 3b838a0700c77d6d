#pragma once
// The 2D flexible boundary of Liu & Yang (2020) section 3.2: each lateral wall
// is a chain of N_l segments over N_l + 1 nodes whose end nodes (vertices) ride
// on the platens. One servo per segment (Eq. 6, no-contact Eq. 8), interior
// node velocity from its two segments (Eq. 9), vertex = platen velocity plus
// the horizontal part (Eq. 13), protruding node elimination (Fig. 4).
#include <string>
#include <vector>

#include "boundary/lateral.hpp"

namespace flexdem {

struct FlexibleChainSpec {
  int segments = 15;          // N_l per side
  double x_left = 0.0;        // [m] x of the left rigid wall at replacement
  double x_right = 0.0;       // [m] x of the right rigid wall at replacement
  NodeWeights weights = NodeWeights::Constant;
  std::uint16_t group = 2;
  std::uint16_t material = 0;
};

class FlexibleChain final : public LateralBoundary<2> {
 public:
  static FlexibleChain build(Walls<2>& walls, const FlexibleChainSpec& spec, PlatenIds<2> platens,
                             ServoSettings servo);

  std::string_view kind() const override { return "flexible"; }
  void control(Walls<2>& walls, const StepContext& ctx) override;
  void after_move(Walls<2>& walls, const StepContext& ctx) override;
  void archive(Archive& a) override {
    for (Chain& c : chains_) a.pod(c.lo), a.pod(c.hi), a.vec(c.x_build), a.vec(c.seg_servo);
    a.pod(eliminated_nodes), a.pod(inverted_pieces), a.pod(clamped_steps), a.vec(events);
  }
  double pressure(const Walls<2>& w) const override;
  double area(const Walls<2>& w) const override;
  std::vector<PiecePressure> pieces(const Walls<2>& w, const ContactSystem<2>& c,
                                    const ParticleStore<2>& p) const override;
  double enclosed_volume(const Walls<2>& w) const override;
  bool contains(const Walls<2>& w, const Vec2& x) const override;
  std::vector<std::pair<double, double>> profile(const Walls<2>& w) const override;

  struct Chain {
    int side = 1;                    // -1 left, +1 right
    std::vector<NodeId> nodes;       // bottom to top
    std::vector<PieceId> segments;   // segment k joins nodes k and k+1
    std::vector<double> x_build;     // node x at replacement
    int lo = 0, hi = 0;              // current bottom and top vertex (node indices)
    std::vector<double> seg_velocity;  // [m/s] servo velocity of each segment, outward
    std::vector<Vec2> seg_normal;      // outward unit normals
    std::vector<double> seg_length;
    std::vector<ServoState> seg_servo;
  };
  const Chain& chain(int side) const { return side > 0 ? chains_[1] : chains_[0]; }
  /// Closed polygon: right chain bottom to top, then left chain top to bottom.
  std::vector<Vec2> polygon(const Walls<2>& w) const;
  /// Outward lateral displacement of every active node: max minus min [m].
  double bulge(const Walls<2>& w) const;
  int active_segments() const;

  std::uint64_t eliminated_nodes = 0;
  std::uint64_t inverted_pieces = 0;
  std::vector<std::string> events;  // one line per protruding-node elimination

 private:
  Chain chains_[2];
  NodeWeights weights_ = NodeWeights::Constant;
};

}  // namespace flexdem
