#include "contact/contact_law.hpp"

#include <array>

namespace flexdem {

namespace {

constexpr std::array<LawInfo, 2> kLaws{{
    {LawKind::Linear, "linear", "linear normal spring, incremental shear spring, Coulomb slip"},
    {LawKind::RollingResistanceLinear, "rrlinear",
     "linear + rolling spring kr = ks*Rbar^2 limited to mu_r*Rbar*Fn (PFC rolling resistance linear)"},
}};

}  // namespace

std::span<const LawInfo> law_registry() { return kLaws; }

const LawInfo* find_law(std::string_view name) {
  for (const auto& l : kLaws)
    if (l.name == name) return &l;
  return nullptr;
}

std::string_view law_name(LawKind kind) {
  for (const auto& l : kLaws)
    if (l.kind == kind) return l.name;
  return "?";
}

}  // namespace flexdem
