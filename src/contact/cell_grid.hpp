#pragma once
// Sorted cell grid (counting sort of particle slots by cell) for the broad phase.
//
// Periodic dimensions (set_periodic): the grid spans the box [lo, hi) exactly there, with
// at least 3 cells, and the stencil wraps around; a pair found through the seam carries
// its image code (image_code below): j's image nearest i is x_j + image_shift(code).
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <stdexcept>
#include <type_traits>
#include <utility>
#include <vector>

#include "core/vec.hpp"

namespace flexdem {

/// Image codes: per dimension w in {-1, 0, 1} (j's image is x_j + w L), code = sum (w_d + 1) 3^d.
template <int Dim>
inline constexpr int kImageCodes = Dim == 2 ? 9 : 27;
template <int Dim>
inline constexpr int kNoImage = (kImageCodes<Dim> - 1) / 2;  // w = 0 in every dimension
/// The code of the opposite image (the pair seen from j).
template <int Dim>
constexpr int opposite_image(int code) { return kImageCodes<Dim> - 1 - code; }

template <int Dim>
class CellGrid {
 public:
  /// Periodic dimensions of the box [lo, hi) (positions are expected inside it there).
  void set_periodic(const std::array<bool, Dim>& periodic, const Vec<Dim>& lo, const Vec<Dim>& hi) {
    periodic_ = periodic;
    box_lo_ = lo;
    box_hi_ = hi;
  }

  /// Bins all positions into cubic cells of at least `min_cell` [m]. The cell
  /// size grows when the bounding box would need more than `max_cells` cells
  /// (a particle far away must not blow up memory).
  void build(std::span<const Vec<Dim>> pos, double min_cell, std::size_t max_cells) {
    Vec<Dim> lo, hi;
    for (int d = 0; d < Dim; ++d) {
      lo[d] = pos.empty() ? 0.0 : pos[0][d];
      hi[d] = lo[d];
    }
    for (const auto& x : pos)
      for (int d = 0; d < Dim; ++d) {
        lo[d] = std::min(lo[d], x[d]);
        hi[d] = std::max(hi[d], x[d]);
      }
    for (int d = 0; d < Dim; ++d)
      if (periodic_[d]) lo[d] = box_lo_[d];
    double cell = min_cell;
    for (;;) {
      std::size_t total = 1;
      for (int d = 0; d < Dim; ++d) {
        if (periodic_[d]) {  // whole cells that span the period exactly
          dims_[d] = std::max(1, static_cast<int>(std::floor((box_hi_[d] - box_lo_[d]) / cell)));
          cell_[d] = (box_hi_[d] - box_lo_[d]) / dims_[d];
        } else {
          dims_[d] = static_cast<int>(std::floor((hi[d] - lo[d]) / cell)) + 1;
          cell_[d] = cell;
        }
        total *= static_cast<std::size_t>(dims_[d]);
      }
      if (total <= std::max<std::size_t>(max_cells, 1)) break;
      cell *= 1.5;
    }
    for (int d = 0; d < Dim; ++d)
      if (periodic_[d] && dims_[d] < 3)
        throw std::invalid_argument("periodic box: a side must hold at least 3 cells of 2 rmax + skin");
    origin_ = lo;
    std::size_t total = 1;
    for (int d = 0; d < Dim; ++d) total *= static_cast<std::size_t>(dims_[d]);
    cell_start_.assign(total + 1, 0);
    cell_of_.resize(pos.size());
    for (std::size_t i = 0; i < pos.size(); ++i) {
      cell_of_[i] = static_cast<std::uint32_t>(linear(coords(pos[i])));
      ++cell_start_[cell_of_[i] + 1];
    }
    for (std::size_t c = 0; c < total; ++c) cell_start_[c + 1] += cell_start_[c];
    sorted_.resize(pos.size());
    std::vector<std::uint32_t> fill(cell_start_.begin(), cell_start_.end() - 1);
    for (std::size_t i = 0; i < pos.size(); ++i) sorted_[fill[cell_of_[i]]++] = static_cast<std::uint32_t>(i);
  }

  /// Calls f(i, j) (or f(i, j, image_code) if f takes it) once for every unordered pair of
  /// slots in the same or adjacent cells (through the seam of periodic dimensions).
  template <class F>
  void for_each_candidate_pair(F&& f) const {
    for_each_candidate_pair(0, cell_count(), f);
  }
  /// The pairs whose first cell (in the order of the stencil) is in [first, last): blocks
  /// of cells split the pairs without overlap.
  template <class F>
  void for_each_candidate_pair(std::size_t first, std::size_t last, F&& f) const {
    for_each_neighbourhood(first, last, [&](std::uint32_t b0, std::uint32_t e0, const Run* runs, int count) {
      auto visit = [&](std::uint32_t i, std::uint32_t j, int code) {
        if constexpr (std::is_invocable_v<F&, std::uint32_t, std::uint32_t, int>) f(i, j, code);
        else f(i, j);
      };
      for (std::uint32_t a = b0; a < e0; ++a)
        for (std::uint32_t b = a + 1; b < e0; ++b) visit(sorted_[a], sorted_[b], kNoImage<Dim>);
      for (int r = 0; r < count; ++r)
        for (std::uint32_t a = b0; a < e0; ++a)
          for (std::uint32_t b = runs[r].begin; b < runs[r].end; ++b) visit(sorted_[a], sorted_[b], runs[r].code);
    });
  }

  /// Slots [begin, end) of cell_order(), all of them seen through one image code.
  struct Run {
    std::uint32_t begin, end;
    int code;
  };
  /// For every non-empty cell in [first, last): f(begin, end, runs, count), its slots being
  /// cell_order()[begin, end) and its neighbours later in the stencil those of runs[0, count).
  /// Neighbour cells whose slots follow each other (along x, seen through the same image) are
  /// one run: in 3D five runs, not thirteen cells, away from the seams.
  template <class F>
  void for_each_neighbourhood(std::size_t first, std::size_t last, F&& f) const {
    const auto offsets = half_stencil();
    std::array<Run, kHalfStencil> runs;
    std::array<int, Dim> c{};
    for (std::size_t cell = first; cell < last; ++cell) {
      const auto [b0, e0] = range(cell);
      if (b0 == e0) continue;
      unlinear(cell, c);
      int count = 0;
      for (const auto& o : offsets) {
        std::array<int, Dim> nc;
        bool ok = true;
        int code = 0, scale = 1;
        for (int d = 0; d < Dim; ++d) {
          nc[d] = c[d] + o[d];
          int w = 0;
          if (periodic_[d]) {
            if (nc[d] < 0) nc[d] += dims_[d], w = -1;
            else if (nc[d] >= dims_[d]) nc[d] -= dims_[d], w = 1;
          }
          ok = ok && nc[d] >= 0 && nc[d] < dims_[d];
          code += (w + 1) * scale;
          scale *= 3;
        }
        if (!ok) continue;
        const auto [b1, e1] = range(linear(nc));
        if (b1 == e1) continue;
        Run* back = count > 0 ? &runs[static_cast<std::size_t>(count - 1)] : nullptr;
        if (back && back->end == b1 && back->code == code) back->end = e1;
        else runs[static_cast<std::size_t>(count++)] = Run{b1, e1, code};
      }
      f(b0, e0, runs.data(), count);
    }
  }

  /// Calls f(i) for every slot whose cell overlaps the box [lo, hi].
  template <class F>
  void for_each_in_box(const Vec<Dim>& lo, const Vec<Dim>& hi, F&& f) const {
    std::array<int, Dim> a, b;
    for (int d = 0; d < Dim; ++d) {
      a[d] = std::clamp(static_cast<int>(std::floor((lo[d] - origin_[d]) / cell_[d])), 0, dims_[d] - 1);
      b[d] = std::clamp(static_cast<int>(std::floor((hi[d] - origin_[d]) / cell_[d])), 0, dims_[d] - 1);
      if (hi[d] < origin_[d] || lo[d] > origin_[d] + dims_[d] * cell_[d]) return;
    }
    std::array<int, Dim> c = a;
    for (;;) {
      const auto [b0, e0] = range(linear(c));
      for (std::uint32_t k = b0; k < e0; ++k) f(sorted_[k]);
      int d = 0;
      for (; d < Dim; ++d) {
        if (++c[d] <= b[d]) break;
        c[d] = a[d];
      }
      if (d == Dim) break;
    }
  }

  /// Slots in cell order (within a cell, by slot): the order of the last build.
  std::span<const std::uint32_t> cell_order() const { return sorted_; }
  /// The slots were renumbered (slot s is now new_of_old[s]) without moving: the grid stays valid.
  void renumber(std::span<const std::uint32_t> new_of_old) {
    std::vector<std::uint32_t> cell_of(cell_of_.size());
    for (std::size_t s = 0; s < cell_of_.size(); ++s) cell_of[new_of_old[s]] = cell_of_[s];
    cell_of_ = std::move(cell_of);
    for (auto& k : sorted_) k = new_of_old[k];
  }

  /// Image shift of a code: what to add to x_j for the image nearest i.
  Vec<Dim> image_shift(int code) const {
    Vec<Dim> s;
    for (int d = 0; d < Dim; ++d, code /= 3) s[d] = (code % 3 - 1) * (box_hi_[d] - box_lo_[d]);
    return s;
  }
  double cell_size(int d = 0) const { return cell_[d]; }
  std::size_t cell_count() const { return cell_start_.empty() ? 0 : cell_start_.size() - 1; }
  /// The largest linear offset of the half stencil (a cell to its last neighbour in the sweep):
  /// nx + 1 in 2D, nx ny + nx + 1 in 3D. In cell order, a row's partners lie at most this many
  /// cells on.
  std::size_t stencil_reach() const {
    std::size_t reach = 1, layer = 1;
    for (int d = 0; d + 1 < Dim; ++d) {
      layer *= static_cast<std::size_t>(dims_[d]);
      reach += layer;
    }
    return reach;
  }

 private:
  std::array<int, Dim> coords(const Vec<Dim>& x) const {
    std::array<int, Dim> c;
    for (int d = 0; d < Dim; ++d)
      c[d] = std::clamp(static_cast<int>((x[d] - origin_[d]) / cell_[d]), 0, dims_[d] - 1);
    return c;
  }
  std::size_t linear(const std::array<int, Dim>& c) const {
    std::size_t k = 0;
    for (int d = Dim - 1; d >= 0; --d) k = k * static_cast<std::size_t>(dims_[d]) + static_cast<std::size_t>(c[d]);
    return k;
  }
  void unlinear(std::size_t k, std::array<int, Dim>& c) const {
    for (int d = 0; d < Dim; ++d) {
      c[d] = static_cast<int>(k % static_cast<std::size_t>(dims_[d]));
      k /= static_cast<std::size_t>(dims_[d]);
    }
  }
  std::pair<std::uint32_t, std::uint32_t> range(std::size_t cell) const {
    return {cell_start_[cell], cell_start_[cell + 1]};
  }
  static constexpr int kHalfStencil = Dim == 2 ? 4 : 13;
  /// Neighbour offsets o with o > 0 in lexicographic order: each adjacent cell pair once.
  static std::vector<std::array<int, Dim>> half_stencil() {
    std::vector<std::array<int, Dim>> out;
    std::array<int, Dim> o;
    const int n = Dim == 2 ? 9 : 27;
    for (int k = 0; k < n; ++k) {
      int r = k;
      for (int d = 0; d < Dim; ++d) {
        o[d] = r % 3 - 1;
        r /= 3;
      }
      // keep o if its last non-zero component (most significant) is positive
      int lead = 0;
      for (int d = Dim - 1; d >= 0; --d)
        if (o[d] != 0) {
          lead = o[d];
          break;
        }
      if (lead > 0) out.push_back(o);
    }
    return out;
  }

  Vec<Dim> origin_;
  std::array<double, Dim> cell_{};
  std::array<bool, Dim> periodic_{};
  Vec<Dim> box_lo_, box_hi_;
  std::array<int, Dim> dims_{};
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::uint32_t> cell_of_;
  std::vector<std::uint32_t> sorted_;
};

}  // namespace flexdem
