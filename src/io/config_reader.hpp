#pragma once
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "core/types.hpp"

namespace flexdem {

/// Allowed interval for a number. Unset bounds are open; NaN and infinities are
/// always out of range, with or without bounds.
struct Range {
  std::optional<double> min = std::nullopt, max = std::nullopt;
  bool min_exclusive = false, max_exclusive = false;

  static Range positive() { return {0.0, std::nullopt, true, false}; }        // > 0
  static Range non_negative() { return {0.0, std::nullopt, false, false}; }   // >= 0
  static Range at_least(double lo) { return {lo, std::nullopt, false, false}; }
  static Range closed(double lo, double hi) { return {lo, hi, false, false}; }  // [lo, hi]
};

/// A strict TOML configuration reader.
///
/// Keys are dotted paths ("material.kn"); elements of an array of tables
/// ([[walls]]) are addressed by index ("walls.0.kind"). Every getter records its
/// key as known and its effective value (the file's, or the default) for
/// resolved_toml(). Overrides (apply_override) must be applied before reading.
/// All user errors are InputError with a message that starts "config error: "
/// and names the key and what is allowed.
class ConfigReader {
 public:
  /// InputError "cannot read config 'PATH': ..." if the file cannot be read;
  /// parse errors name "PATH:LINE:COLUMN".
  static ConfigReader from_file(const std::filesystem::path& path);
  static ConfigReader from_string(std::string_view toml, std::string source_name = "<string>");

  ConfigReader(ConfigReader&&) noexcept;
  ConfigReader& operator=(ConfigReader&&) noexcept;
  ~ConfigReader();

  /// A --set override "dotted.key=value". The value is TOML ("1e8", "1000",
  /// "true", "\"rigid\"", "[5, 10]"); anything that does not parse as a TOML
  /// value and does not start with one of [ { " ' is taken as a bare string
  /// (rigid -> "rigid"). Missing tables are created; an existing array of
  /// tables can be indexed ("walls.0.kind=plane"), or appended to with index
  /// == its size. InputError if there is no '=', the key is empty or a part of
  /// the path is a value rather than a table.
  void apply_override(std::string_view assignment);

  /// `unit` ("Pa", "m", "steps") is stated in the error messages of the key.
  double get_double(std::string_view key, double def, Range r = {}, std::string_view unit = {});
  std::optional<double> get_optional_double(std::string_view key, Range r = {}, std::string_view unit = {});
  /// A float is accepted only if it is integral (1e4).
  std::int64_t get_int(std::string_view key, std::int64_t def, Range r = {}, std::string_view unit = {});
  bool get_bool(std::string_view key, bool def);
  /// `allowed` empty means any string.
  std::string get_string(std::string_view key, std::string def,
                         std::span<const std::string_view> allowed = {});
  std::vector<double> get_double_array(std::string_view key, std::vector<double> def,
                                       Range r = {});
  std::vector<std::int64_t> get_int_array(std::string_view key, std::vector<std::int64_t> def,
                                          Range r = {});

  bool has(std::string_view key) const;
  /// Names (sorted) of the sub-tables of the table at `key` ("" = top level);
  /// empty if absent. Arrays of tables are not listed: use array_size.
  std::vector<std::string> child_tables(std::string_view key) const;
  /// Length of the array of tables at `key` ([[walls]]); 0 if absent.
  std::size_t array_size(std::string_view key) const;
  /// Marks a key, or a whole sub-table ("study"), as known without reading it.
  /// A declared subtree present in the config is copied verbatim into
  /// resolved_toml().
  void declare(std::string_view key);

  /// Throws InputError listing every key of the config that was never read or
  /// declared, each with the known keys of its table (and a "did you mean").
  /// Empty tables are ignored.
  void check_unknown_keys() const;

  /// Every key read, with its effective value (defaults filled in), plus the
  /// declared subtrees, as TOML text sorted by table. Parsing it with a fresh
  /// ConfigReader and reading it with the same getters gives the same values.
  std::string resolved_toml() const;

  const std::string& source_name() const;

 private:
  struct Impl;
  explicit ConfigReader(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace flexdem
