#include "io/json.hpp"

#include <fmt/format.h>

#include <cmath>

namespace flexdem {

namespace {
std::string number(double v) { return std::isfinite(v) ? fmt::format("{:.10g}", v) : "null"; }
}  // namespace

std::string JsonObject::quote(std::string_view s) {
  std::string out = "\"";
  for (char c : s) {
    switch (c) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\n': out += "\\n"; break;
      case '\t': out += "\\t"; break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) out += fmt::format("\\u{:04x}", c);
        else out += c;
    }
  }
  return out + "\"";
}

JsonObject& JsonObject::set_raw(std::string_view key, std::string json) {
  for (auto& [k, v] : items_)
    if (k == key) {
      v = std::move(json);
      return *this;
    }
  items_.emplace_back(std::string(key), std::move(json));
  return *this;
}

JsonObject& JsonObject::set(std::string_view key, double v) { return set_raw(key, number(v)); }
JsonObject& JsonObject::set(std::string_view key, long long v) { return set_raw(key, fmt::format("{}", v)); }
JsonObject& JsonObject::set(std::string_view key, bool v) { return set_raw(key, v ? "true" : "false"); }
JsonObject& JsonObject::set(std::string_view key, std::string_view v) { return set_raw(key, quote(v)); }

JsonObject& JsonObject::set(std::string_view key, const std::vector<double>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + number(v[i]);
  return set_raw(key, s + "]");
}

JsonObject& JsonObject::set(std::string_view key, const std::vector<std::string>& v) {
  std::string s = "[";
  for (std::size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + quote(v[i]);
  return set_raw(key, s + "]");
}

std::string JsonObject::str() const {
  std::string s = "{\n";
  for (std::size_t i = 0; i < items_.size(); ++i)
    s += fmt::format("  {}: {}{}\n", quote(items_[i].first), items_[i].second, i + 1 < items_.size() ? "," : "");
  return s + "}\n";
}

}  // namespace flexdem
