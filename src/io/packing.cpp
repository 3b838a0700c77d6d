#include "io/packing.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <cmath>
#include <iterator>
#include <stdexcept>
#include <string>

#include "core/types.hpp"
#include "io/atomic_file.hpp"
#include "io/csv.hpp"

namespace flexdem {

namespace {

template <int Dim>
std::vector<std::string> packing_columns() {
  if constexpr (Dim == 2) return {"x", "y", "r"};
  else return {"x", "y", "z", "r"};
}

std::string join(const std::vector<std::string>& cells) { return fmt::format("{}", fmt::join(cells, ",")); }

}  // namespace

template <int Dim>
void write_packing(const std::filesystem::path& path, const ParticleStore<Dim>& store) {
  fmt::memory_buffer out;
  fmt::format_to(std::back_inserter(out), "{}\n", join(packing_columns<Dim>()));
  for (std::size_t i = 0; i < store.n_local; ++i) {
    for (int d = 0; d < Dim; ++d) fmt::format_to(std::back_inserter(out), "{:.17g},", store.position[i][d]);
    fmt::format_to(std::back_inserter(out), "{:.17g}\n", store.radius[i]);
  }
  write_file_atomic(path, std::string_view(out.data(), out.size()));
}

template <int Dim>
std::vector<PackingRow<Dim>> read_packing(const std::filesystem::path& path) {
  const CsvData data = read_csv(path);
  const auto expected = packing_columns<Dim>();
  if (data.header != expected) {
    const bool other_dim = data.header == packing_columns<5 - Dim>();
    throw InputError(fmt::format("packing '{}' has the columns '{}'{}; a {}D run expects '{}'", path.string(),
                                 join(data.header), other_dim ? fmt::format(" (a {}D packing)", 5 - Dim) : "", Dim,
                                 join(expected)));
  }
  std::vector<PackingRow<Dim>> rows(data.rows.size());
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (std::size_t c = 0; c < expected.size(); ++c) {
      const double v = data.number(i, c);
      if (!std::isfinite(v))
        throw InputError(fmt::format("packing {}, column '{}': {} is not a finite number", data.where(i),
                                     expected[c], data.rows[i][c]));
      if (c < Dim) rows[i].x[c] = v;
      else rows[i].r = v;
    }
    if (!(rows[i].r > 0.0))
      throw InputError(fmt::format("packing {}: radius {} must be > 0", data.where(i), data.rows[i][Dim]));
  }
  return rows;
}

template <int Dim>
void write_lammps_data(const std::filesystem::path& path, const ParticleStore<Dim>& store, const Vec<Dim>& lo,
                       const Vec<Dim>& hi, double density) {
  static constexpr const char* kAxis = "xyz";
  for (int d = 0; d < Dim; ++d)
    if (!(lo[d] < hi[d]))
      throw std::invalid_argument(fmt::format("LAMMPS box: {}lo = {} must be below {}hi = {}", kAxis[d], lo[d],
                                              kAxis[d], hi[d]));
  if (!(density > 0.0)) throw std::invalid_argument(fmt::format("LAMMPS data: density {} must be > 0", density));
  int types = 1;
  for (std::size_t i = 0; i < store.n_local; ++i) {
    for (int d = 0; d < Dim; ++d)
      if (!(store.position[i][d] >= lo[d] && store.position[i][d] <= hi[d]))
        throw std::invalid_argument(fmt::format("LAMMPS box: particle {} has {} = {}, outside [{}, {}]", store.id[i],
                                                kAxis[d], store.position[i][d], lo[d], hi[d]));
    types = std::max(types, store.material[i] + 1);
  }

  fmt::memory_buffer out;
  const auto o = std::back_inserter(out);
  fmt::format_to(o, "LAMMPS data file written by flexdem, {}D, atom_style sphere\n\n", Dim);
  fmt::format_to(o, "{} atoms\n{} atom types\n\n", store.n_local, types);
  for (int d = 0; d < Dim; ++d) fmt::format_to(o, "{:.17g} {:.17g} {}lo {}hi\n", lo[d], hi[d], kAxis[d], kAxis[d]);
  if constexpr (Dim == 2) fmt::format_to(o, "-0.5 0.5 zlo zhi\n");
  fmt::format_to(o, "\nAtoms # sphere\n\n");
  for (std::size_t i = 0; i < store.n_local; ++i) {
    const double r = store.radius[i];
    // 2D: LAMMPS takes mass = density * 4/3 pi r^3; match flexdem's density * pi r^2.
    const double rho = Dim == 2 ? 0.75 * density / r : density;
    fmt::format_to(o, "{} {} {:.17g} {:.17g}", store.id[i] + 1, store.material[i] + 1, 2.0 * r, rho);
    for (int d = 0; d < Dim; ++d) fmt::format_to(o, " {:.17g}", store.position[i][d]);
    if constexpr (Dim == 2) fmt::format_to(o, " 0");
    fmt::format_to(o, "\n");
  }
  write_file_atomic(path, std::string_view(out.data(), out.size()));
}

template void write_packing<2>(const std::filesystem::path&, const ParticleStore<2>&);
template void write_packing<3>(const std::filesystem::path&, const ParticleStore<3>&);
template std::vector<PackingRow<2>> read_packing<2>(const std::filesystem::path&);
template std::vector<PackingRow<3>> read_packing<3>(const std::filesystem::path&);
template void write_lammps_data<2>(const std::filesystem::path&, const ParticleStore<2>&, const Vec<2>&,
                                   const Vec<2>&, double);
template void write_lammps_data<3>(const std::filesystem::path&, const ParticleStore<3>&, const Vec<3>&,
                                   const Vec<3>&, double);

}  // namespace flexdem
