#pragma once
// A flat JSON object writer for run summaries (numbers, strings, booleans,
// arrays of numbers or strings), keys kept in insertion order.
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace flexdem {

class JsonObject {
 public:
  JsonObject& set(std::string_view key, double v);
  JsonObject& set(std::string_view key, long long v);
  JsonObject& set(std::string_view key, unsigned long long v) { return set(key, static_cast<long long>(v)); }
  JsonObject& set(std::string_view key, int v) { return set(key, static_cast<long long>(v)); }
  JsonObject& set(std::string_view key, std::size_t v) { return set(key, static_cast<long long>(v)); }
  JsonObject& set(std::string_view key, bool v);
  JsonObject& set(std::string_view key, std::string_view v);
  JsonObject& set(std::string_view key, const char* v) { return set(key, std::string_view(v)); }
  JsonObject& set(std::string_view key, const std::vector<double>& v);
  JsonObject& set(std::string_view key, const std::vector<std::string>& v);
  JsonObject& set_raw(std::string_view key, std::string json);
  std::string str() const;

  static std::string quote(std::string_view s);

 private:
  std::vector<std::pair<std::string, std::string>> items_;
};

}  // namespace flexdem
