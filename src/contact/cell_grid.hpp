#pragma once
// Sorted cell grid (counting sort of particle slots by cell) for the broad phase.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <span>
#include <utility>
#include <vector>

#include "core/vec.hpp"

namespace flexdem {

template <int Dim>
class CellGrid {
 public:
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
    cell_ = min_cell;
    for (;;) {
      std::size_t total = 1;
      for (int d = 0; d < Dim; ++d) {
        dims_[d] = static_cast<int>(std::floor((hi[d] - lo[d]) / cell_)) + 1;
        total *= static_cast<std::size_t>(dims_[d]);
      }
      if (total <= std::max<std::size_t>(max_cells, 1)) break;
      cell_ *= 1.5;
    }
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

  /// Calls f(i, j) once for every unordered pair of slots in the same or adjacent cells.
  template <class F>
  void for_each_candidate_pair(F&& f) const {
    for_each_candidate_pair(0, cell_count(), f);
  }
  /// The pairs whose first cell (in the order of the stencil) is in [first, last): blocks
  /// of cells split the pairs without overlap.
  template <class F>
  void for_each_candidate_pair(std::size_t first, std::size_t last, F&& f) const {
    const auto offsets = half_stencil();
    std::array<int, Dim> c{};
    for (std::size_t cell = first; cell < last; ++cell) {
      const auto [b0, e0] = range(cell);
      if (b0 == e0) continue;
      unlinear(cell, c);
      for (std::uint32_t a = b0; a < e0; ++a)
        for (std::uint32_t b = a + 1; b < e0; ++b) f(sorted_[a], sorted_[b]);
      for (const auto& o : offsets) {
        std::array<int, Dim> nc;
        bool ok = true;
        for (int d = 0; d < Dim; ++d) {
          nc[d] = c[d] + o[d];
          ok = ok && nc[d] >= 0 && nc[d] < dims_[d];
        }
        if (!ok) continue;
        const auto [b1, e1] = range(linear(nc));
        for (std::uint32_t a = b0; a < e0; ++a)
          for (std::uint32_t b = b1; b < e1; ++b) f(sorted_[a], sorted_[b]);
      }
    }
  }

  /// Calls f(i) for every slot whose cell overlaps the box [lo, hi].
  template <class F>
  void for_each_in_box(const Vec<Dim>& lo, const Vec<Dim>& hi, F&& f) const {
    std::array<int, Dim> a, b;
    for (int d = 0; d < Dim; ++d) {
      a[d] = std::clamp(static_cast<int>(std::floor((lo[d] - origin_[d]) / cell_)), 0, dims_[d] - 1);
      b[d] = std::clamp(static_cast<int>(std::floor((hi[d] - origin_[d]) / cell_)), 0, dims_[d] - 1);
      if (hi[d] < origin_[d] || lo[d] > origin_[d] + dims_[d] * cell_) return;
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

  double cell_size() const { return cell_; }
  std::size_t cell_count() const { return cell_start_.empty() ? 0 : cell_start_.size() - 1; }

 private:
  std::array<int, Dim> coords(const Vec<Dim>& x) const {
    std::array<int, Dim> c;
    for (int d = 0; d < Dim; ++d)
      c[d] = std::clamp(static_cast<int>((x[d] - origin_[d]) / cell_), 0, dims_[d] - 1);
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
  double cell_ = 1.0;
  std::array<int, Dim> dims_{};
  std::vector<std::uint32_t> cell_start_;
  std::vector<std::uint32_t> cell_of_;
  std::vector<std::uint32_t> sorted_;
};

}  // namespace flexdem
