#include "io/config_reader.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <system_error>
#include <toml++/toml.h>
#include <unordered_set>
#include <utility>
#include <variant>

namespace flexdem {

namespace {

// ---------------------------------------------------------------------------
// Keys

std::vector<std::string> split_key(std::string_view key) {
  std::vector<std::string> segs;
  if (key.empty()) return segs;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = key.find('.', start);
    segs.emplace_back(key.substr(start, dot == std::string_view::npos ? std::string_view::npos
                                                                      : dot - start));
    if (dot == std::string_view::npos) break;
    start = dot + 1;
  }
  return segs;
}

std::string join_key(const std::vector<std::string>& segs, std::size_t count) {
  std::string out;
  for (std::size_t i = 0; i < count; ++i) {
    if (i) out += '.';
    out += segs[i];
  }
  return out;
}

std::optional<std::size_t> parse_index(std::string_view seg) {
  if (seg.empty() || seg.size() > 9) return std::nullopt;
  std::size_t value = 0;
  const auto [ptr, ec] = std::from_chars(seg.data(), seg.data() + seg.size(), value);
  if (ec != std::errc{} || ptr != seg.data() + seg.size()) return std::nullopt;
  return value;
}

bool is_prefix_or_equal(std::string_view prefix, std::string_view key) {
  if (prefix.empty()) return true;
  if (key.size() < prefix.size() || key.substr(0, prefix.size()) != prefix) return false;
  return key.size() == prefix.size() || key[prefix.size()] == '.';
}

/// "walls.3.kind" -> "walls.#.kind", so the keys read in one element of an
/// array of tables count as the known keys of every element.
std::string normalise(std::string_view key) {
  auto segs = split_key(key);
  for (auto& s : segs)
    if (parse_index(s)) s.assign(1, '#');
  return join_key(segs, segs.size());
}

std::string_view trim(std::string_view s) {
  const auto ws = " \t\r\n";
  const auto b = s.find_first_not_of(ws);
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(ws);
  return s.substr(b, e - b + 1);
}

/// Optimal string alignment distance (Levenshtein plus transpositions).
std::size_t edit_distance(std::string_view a, std::string_view b) {
  const std::size_t n = a.size(), m = b.size();
  std::vector<std::vector<std::size_t>> d(n + 1, std::vector<std::size_t>(m + 1));
  for (std::size_t i = 0; i <= n; ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= m; ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= n; ++i)
    for (std::size_t j = 1; j <= m; ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  return d[n][m];
}

// ---------------------------------------------------------------------------
// TOML text

std::string quote_string(std::string_view s) {
  std::string out = "\"";
  for (const char ch : s) {
    const auto c = static_cast<unsigned char>(ch);
    switch (ch) {
      case '"': out += "\\\""; break;
      case '\\': out += "\\\\"; break;
      case '\b': out += "\\b"; break;
      case '\t': out += "\\t"; break;
      case '\n': out += "\\n"; break;
      case '\f': out += "\\f"; break;
      case '\r': out += "\\r"; break;
      default:
        if (c < 0x20 || c == 0x7f)
          out += fmt::format("\\u{:04X}", static_cast<unsigned>(c));
        else
          out += ch;
    }
  }
  out += '"';
  return out;
}

std::string quote_key(std::string_view k) {
  const bool bare = !k.empty() && std::all_of(k.begin(), k.end(), [](char c) {
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
           c == '_' || c == '-';
  });
  return bare ? std::string(k) : quote_string(k);
}

/// Shortest text that reads back as the same double, always a TOML float.
std::string format_double(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v < 0 ? "-inf" : "inf";
  std::string s = fmt::format("{}", v);
  if (s.find_first_of(".eE") == std::string::npos) s += ".0";
  return s;
}

/// Plain number text for messages ("-5", "0.5", "100000000").
std::string format_number(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v < 0 ? "-inf" : "inf";
  return fmt::format("{}", v);
}

bool is_array_of_tables(const toml::node& n) {
  const auto* arr = n.as_array();
  if (!arr || arr->empty()) return false;
  return std::all_of(arr->begin(), arr->end(), [](const toml::node& e) { return e.is_table(); });
}

std::string emit_value(const toml::node& n);

std::string emit_inline_table(const toml::table& t) {
  if (t.empty()) return "{}";
  std::string out = "{ ";
  bool first = true;
  for (const auto& [k, v] : t) {
    if (!first) out += ", ";
    first = false;
    out += quote_key(k.str()) + " = " + emit_value(v);
  }
  return out + " }";
}

std::string emit_value(const toml::node& n) {
  if (const auto* s = n.as_string()) return quote_string(s->get());
  if (const auto* i = n.as_integer()) return fmt::format("{}", i->get());
  if (const auto* f = n.as_floating_point()) return format_double(f->get());
  if (const auto* b = n.as_boolean()) return b->get() ? "true" : "false";
  if (const auto* a = n.as_array()) {
    std::string out = "[";
    bool first = true;
    for (const auto& e : *a) {
      if (!first) out += ", ";
      first = false;
      out += emit_value(e);
    }
    return out + "]";
  }
  if (const auto* t = n.as_table()) return emit_inline_table(*t);
  // Dates and times: toml++ writes them in TOML syntax.
  std::ostringstream os;
  n.visit([&os](const auto& v) {
    if constexpr (toml::is_date<decltype(v)> || toml::is_time<decltype(v)> ||
                  toml::is_date_time<decltype(v)>)
      os << v;
  });
  return os.str();
}

/// Emits the plain values of `t`, then its sub-tables and arrays of tables
/// under headers, depth first; std::map order keeps everything sorted.
void emit_table(std::string& out, const toml::table& t, const std::string& path) {
  for (const auto& [k, v] : t) {
    if (v.is_table() || is_array_of_tables(v)) continue;
    out += quote_key(k.str()) + " = " + emit_value(v) + "\n";
  }
  for (const auto& [k, v] : t) {
    const std::string sub = path.empty() ? quote_key(k.str()) : path + "." + quote_key(k.str());
    if (const auto* st = v.as_table()) {
      const bool has_plain = std::any_of(st->begin(), st->end(), [](const auto& kv) {
        return !kv.second.is_table() && !is_array_of_tables(kv.second);
      });
      if (has_plain || st->empty()) {
        if (!out.empty()) out += '\n';
        out += "[" + sub + "]\n";
      }
      emit_table(out, *st, sub);
    } else if (is_array_of_tables(v)) {
      for (const auto& e : *v.as_array()) {
        if (!out.empty()) out += '\n';
        out += "[[" + sub + "]]\n";
        emit_table(out, *e.as_table(), sub);
      }
    }
  }
}

/// How a value is shown after "got" in a type error.
std::string describe(const toml::node& n) {
  if (n.is_table()) return "a table";
  if (is_array_of_tables(n)) return "an array of tables";
  std::string s = emit_value(n);
  if (s.size() > 60) {
    s.resize(57);
    s += "...";
  }
  return s;
}

/// " Pa", or "" for a key without a unit.
std::string with_unit(std::string_view unit) { return unit.empty() ? std::string() : " " + std::string(unit); }

std::string describe_range(const Range& r, std::string_view unit = {}) {
  std::string lo, hi;
  if (r.min) lo = fmt::format("{} {}{}", r.min_exclusive ? ">" : ">=", format_number(*r.min), with_unit(unit));
  if (r.max) hi = fmt::format("{} {}{}", r.max_exclusive ? "<" : "<=", format_number(*r.max), with_unit(unit));
  if (!lo.empty() && !hi.empty()) return "must be " + lo + " and " + hi;
  if (!lo.empty()) return "must be " + lo;
  if (!hi.empty()) return "must be " + hi;
  return "must be a finite number";
}

bool in_range(double v, const Range& r) {
  if (!std::isfinite(v)) return false;
  if (r.min && (r.min_exclusive ? !(v > *r.min) : !(v >= *r.min))) return false;
  if (r.max && (r.max_exclusive ? !(v < *r.max) : !(v <= *r.max))) return false;
  return true;
}

[[noreturn]] void fail(const std::string& what) { throw InputError("config error: " + what); }

/// The byte offset of the first character that is not well-formed UTF-8 (an overlong form, a
/// surrogate, a code point past U+10FFFF or a broken sequence), or npos.
std::size_t first_invalid_utf8(std::string_view s) {
  for (std::size_t i = 0; i < s.size();) {
    const auto b = static_cast<unsigned char>(s[i]);
    const std::size_t n = b < 0x80 ? 1 : (b >> 5) == 0x6 ? 2 : (b >> 4) == 0xE ? 3 : (b >> 3) == 0x1E ? 4 : 0;
    if (n == 0 || i + n > s.size()) return i;
    std::uint32_t cp = n == 1 ? b : b & (0x7F >> n);
    for (std::size_t k = 1; k < n; ++k) {
      const auto c = static_cast<unsigned char>(s[i + k]);
      if ((c & 0xC0) != 0x80) return i;
      cp = (cp << 6) | (c & 0x3F);
    }
    static constexpr std::uint32_t kMin[5] = {0, 0, 0x80, 0x800, 0x10000};
    if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return i;
    i += n;
  }
  return std::string_view::npos;
}

bool valid_utf8(std::string_view s) { return first_invalid_utf8(s) == std::string_view::npos; }

/// A parse failure at a 1-based line and column (counted in code points).
struct TomlFailure {
  std::size_t line = 1, column = 1;
  std::string what;
};

/// A failure at byte offset `at` of `t`, its column counted in code points.
TomlFailure failure_at(std::string_view t, std::size_t at, std::string what) {
  TomlFailure f{1, 1, std::move(what)};
  for (std::size_t i = 0; i < at && i < t.size(); ++i) {
    if (t[i] == '\n') f.line += 1, f.column = 1;
    else if ((static_cast<unsigned char>(t[i]) & 0xC0) != 0x80) f.column += 1;
  }
  return f;
}

/// In well-formed TOML: the byte offset of the first non-ASCII character that ends the white
/// space skipped after a line-ending backslash in a """ string. Exact because the text parsed:
/// outside strings and comments every quote opens a string and every '#' a comment.
std::optional<std::size_t> non_ascii_after_line_ending_backslash(std::string_view t) {
  const auto is_space = [](char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; };
  const auto quote_run = [&](std::size_t i, char q) {
    std::size_t n = 0;
    while (i + n < t.size() && t[i + n] == q) ++n;
    return n;
  };
  for (std::size_t i = 0; i < t.size(); ++i) {
    const char c = t[i];
    if (c == '#') {
      while (i < t.size() && t[i] != '\n') ++i;
    } else if (c == '\'' || c == '"') {
      const bool multi = quote_run(i, c) >= 3;
      i += multi ? 3 : 1;
      for (; i < t.size(); ++i) {
        if (c == '"' && t[i] == '\\') {
          std::size_t j = i + 1;
          if (!multi || j >= t.size() || !is_space(t[j])) {  // an escape: the next character is its own
            i = j;
            continue;
          }
          while (j < t.size() && is_space(t[j])) ++j;
          if (j < t.size() && static_cast<unsigned char>(t[j]) >= 0x80) return j;
          i = j - 1;
        } else if (t[i] == c && (!multi || quote_run(i, c) >= 3)) {
          if (multi) i += quote_run(i, c) - 1;  // up to two quotes before the closing three are text
          break;
        }
      }
    }
  }
  return std::nullopt;
}

/// toml::parse, made safe for any input. toml++ 3.3's whitespace test reaches
/// __builtin_unreachable for most non-ASCII code points (U+00A1 to U+0499 among them), and it runs
/// that test on characters outside strings and comments and after a """ string's line-ending
/// backslash (found by fuzz/config_fuzz.cpp, e.g. "dim\u00e9 = 2"). Guessing TOML's lexing of
/// malformed text lost to the fuzzer twice, so the text is first parsed with every non-ASCII byte
/// replaced by '~', which TOML allows only in strings and comments: a failure there is the
/// file's own error, reported at the same place; a success proves the file well formed with its
/// non-ASCII text in strings and comments, and only the backslash case is left to find.
std::variant<toml::table, TomlFailure> parse_toml(std::string_view text, std::string_view source) {
  if (const auto at = first_invalid_utf8(text); at != std::string_view::npos)
    return failure_at(text, at, "the text is not valid UTF-8");
  std::string ascii(text);
  const bool has_non_ascii = std::any_of(ascii.begin(), ascii.end(), [](char c) { return c & 0x80; });
  std::replace_if(ascii.begin(), ascii.end(), [](char c) { return (c & 0x80) != 0; }, '~');
  try {
    toml::table checked = toml::parse(ascii, source);
    if (!has_non_ascii) return checked;
  } catch (const toml::parse_error& e) {
    // The sanitised text has one byte per column, so the failure's byte offset is direct.
    std::size_t at = 0;
    for (std::size_t l = 1; l < static_cast<std::size_t>(e.source().begin.line) && at < text.size(); ++l) {
      const std::size_t nl = text.find('\n', at);
      at = nl == std::string_view::npos ? text.size() : nl + 1;  // a line past the last: the end
    }
    at = std::min(text.size(), at + static_cast<std::size_t>(e.source().begin.column) - 1);
    if (at < text.size() && (static_cast<unsigned char>(text[at]) & 0x80))
      return failure_at(text, at, "a non-ASCII character outside a string or comment (keys and values other "
                                   "than strings are ASCII in TOML)");
    return failure_at(text, at, std::string(e.description()));
  }
  if (const auto at = non_ascii_after_line_ending_backslash(text))
    return failure_at(text, *at, "a non-ASCII character right after a line-ending backslash in a \"\"\" string "
                                  "(put an ASCII character first)");
  try {
    return toml::parse(text, source);
  } catch (const toml::parse_error& e) {
    return TomlFailure{static_cast<std::size_t>(e.source().begin.line),
                       static_cast<std::size_t>(e.source().begin.column), std::string(e.description())};
  }
}

void check_range(std::string_view key, double v, const Range& r, std::string_view unit = {}) {
  if (!in_range(v, r))
    fail(fmt::format("{} = {}{} is out of range: {}", key, format_number(v), with_unit(unit), describe_range(r, unit)));
}

/// A number where a double is asked: integers are accepted.
double to_double(std::string_view key, const toml::node& n, std::string_view unit = {}) {
  if (const auto* f = n.as_floating_point()) return f->get();
  if (const auto* i = n.as_integer()) return static_cast<double>(i->get());
  fail(fmt::format("{} must be a number{}, got {}", key, unit.empty() ? "" : fmt::format(" (in {})", unit),
                   describe(n)));
}

/// An integer; a float only if it is integral and representable.
std::int64_t to_int(std::string_view key, const toml::node& n) {
  if (const auto* i = n.as_integer()) return i->get();
  if (const auto* f = n.as_floating_point()) {
    const double v = f->get();
    // 2^63 is exactly representable; anything >= it does not fit.
    if (std::isfinite(v) && v == std::trunc(v) && v >= -9223372036854775808.0 &&
        v < 9223372036854775808.0)
      return static_cast<std::int64_t>(v);
  }
  fail(fmt::format("{} must be an integer, got {}", key, describe(n)));
}

const toml::array& to_array(std::string_view key, const toml::node& n, std::string_view what) {
  const auto* arr = n.as_array();
  if (!arr || is_array_of_tables(n)) fail(fmt::format("{} must be {}, got {}", key, what, describe(n)));
  return *arr;
}

const toml::node* find_node(const toml::node& root, const std::vector<std::string>& segs,
                            std::size_t count) {
  const toml::node* cur = &root;
  for (std::size_t i = 0; i < count && cur; ++i) {
    if (const auto* t = cur->as_table()) {
      cur = t->get(segs[i]);
    } else if (const auto* a = cur->as_array()) {
      const auto idx = parse_index(segs[i]);
      cur = idx ? a->get(*idx) : nullptr;
    } else {
      cur = nullptr;
    }
  }
  return cur;
}

/// Inserts a copy of `value` under `seg` in the container `parent` (a table,
/// or an array padded with empty tables up to the index).
template <typename V>
toml::node* put(toml::node& parent, const std::string& seg, V&& value) {
  if (auto* t = parent.as_table()) {
    auto [it, inserted] = t->insert_or_assign(seg, std::forward<V>(value));
    (void)inserted;
    return &it->second;
  }
  auto* a = parent.as_array();
  const std::size_t idx = parse_index(seg).value_or(0);
  while (a->size() <= idx) a->push_back(toml::table{});
  a->replace(a->cbegin() + static_cast<std::ptrdiff_t>(idx), std::forward<V>(value));
  return a->get(idx);
}

using Value = std::variant<double, std::int64_t, bool, std::string, std::vector<double>,
                           std::vector<std::int64_t>>;

}  // namespace

// ---------------------------------------------------------------------------

struct ConfigReader::Impl {
  toml::table root;
  std::string source;
  std::vector<std::string> known_order;         // keys read, in read order
  std::unordered_set<std::string> known;
  std::vector<std::string> declared;            // declared keys / prefixes
  std::vector<std::string> overridden;          // keys set by --set
  std::map<std::string, Value> resolved;        // key -> effective value
  std::set<std::string> structural_tables;      // returned by child_tables
  std::map<std::string, std::size_t> array_sizes;  // returned by array_size

  const toml::node* find(std::string_view key) const {
    const auto segs = split_key(key);
    return find_node(root, segs, segs.size());
  }

  void mark_known(std::string_view key) {
    if (known.insert(std::string(key)).second) known_order.emplace_back(key);
  }

  bool covered(const std::string& key) const {
    if (known.count(key)) return true;
    return std::any_of(declared.begin(), declared.end(),
                       [&](const std::string& d) { return is_prefix_or_equal(d, key); });
  }

  /// Names directly below `parent` among the known and declared keys.
  std::vector<std::string> known_children(const std::string& parent) const {
    const std::string norm_parent = normalise(parent);
    std::vector<std::string> names;
    auto consider = [&](const std::string& k) {
      const std::string nk = normalise(k);
      if (!is_prefix_or_equal(norm_parent, nk) || nk.size() == norm_parent.size()) return;
      const std::string rest = norm_parent.empty() ? nk : nk.substr(norm_parent.size() + 1);
      const std::string child = rest.substr(0, rest.find('.'));
      if (std::find(names.begin(), names.end(), child) == names.end()) names.push_back(child);
    };
    for (const auto& k : known_order) consider(k);
    for (const auto& k : declared) consider(k);
    for (const auto& [k, n] : array_sizes) consider(k);
    return names;
  }

  std::string unknown_message(const std::string& key) const {
    const bool from_set = std::any_of(overridden.begin(), overridden.end(),
                                      [&](const std::string& o) { return is_prefix_or_equal(o, key); });
    std::string msg = fmt::format("unknown key '{}' {}", key,
                                  from_set ? std::string("set by --set") : "in " + source);
    // Climb to the nearest table that has known keys, and show those. An empty key ("" = 1,
    // found by fuzzing) is one empty part.
    const auto segs = key.empty() ? std::vector<std::string>{""} : split_key(key);
    for (std::size_t depth = segs.size() - 1;; --depth) {
      const std::string parent = join_key(segs, depth);
      const auto names = known_children(parent);
      if (!names.empty()) {
        std::string list;
        for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
        msg += parent.empty() ? fmt::format(" (known top-level keys: {})", list)
                              : fmt::format(" (known keys in [{}]: {})", parent, list);
        const std::string& typo = segs[depth];
        std::string best;
        std::size_t best_d = std::numeric_limits<std::size_t>::max();
        for (const auto& n : names) {
          const std::size_t d = edit_distance(typo, n);
          if (d < best_d) best_d = d, best = n;
        }
        if (best_d <= std::max<std::size_t>(1, std::min<std::size_t>(3, typo.size() / 3)) &&
            best_d < typo.size())
          msg += fmt::format("; did you mean '{}'?", parent.empty() ? best : parent + "." + best);
        break;
      }
      if (depth == 0) break;
    }
    return msg;
  }

  void collect_unknown(const toml::node& n, const std::string& path,
                       std::vector<std::string>& out) const {
    if (!path.empty() && covered(path)) return;
    if (const auto* t = n.as_table()) {
      for (const auto& [k, v] : *t)
        collect_unknown(v, path.empty() ? std::string(k.str()) : path + "." + std::string(k.str()),
                        out);
    } else if (is_array_of_tables(n)) {
      const auto& a = *n.as_array();
      for (std::size_t i = 0; i < a.size(); ++i)
        collect_unknown(*a.get(i), fmt::format("{}.{}", path, i), out);
    } else if (!(n.is_array() && n.as_array()->empty() && array_sizes.count(path))) {
      out.push_back(path);  // (an empty [[array]] asked for by array_size is known)
    }
  }

  /// The container in `out` at segs[0..count), created as needed; an array
  /// where the config has an array there, a table otherwise.
  toml::node& ensure(toml::table& out, const std::vector<std::string>& segs,
                     std::size_t count) const {
    toml::node* cur = &out;
    for (std::size_t i = 0; i < count; ++i) {
      const toml::node* src = find_node(root, segs, i + 1);
      const bool want_array = src && src->is_array();
      toml::node* next = nullptr;
      if (const auto* t = cur->as_table()) {
        next = const_cast<toml::node*>(t->get(segs[i]));
      } else if (const auto* a = cur->as_array()) {
        const auto idx = parse_index(segs[i]);
        next = idx ? const_cast<toml::node*>(a->get(*idx)) : nullptr;
      }
      if (next && (want_array ? next->is_array() : next->is_table())) {
        cur = next;
      } else if (want_array) {
        cur = put(*cur, segs[i], toml::array{});
      } else {
        cur = put(*cur, segs[i], toml::table{});
      }
    }
    return *cur;
  }

  void record(std::string_view key, Value v) { resolved.insert_or_assign(std::string(key), std::move(v)); }
};

ConfigReader::ConfigReader(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ConfigReader::ConfigReader(ConfigReader&&) noexcept = default;
ConfigReader& ConfigReader::operator=(ConfigReader&&) noexcept = default;
ConfigReader::~ConfigReader() = default;

const std::string& ConfigReader::source_name() const { return impl_->source; }

ConfigReader ConfigReader::from_file(const std::filesystem::path& path) {
  std::error_code ec;
  const auto status = std::filesystem::status(path, ec);
  std::string why;
  if (!std::filesystem::exists(status))
    why = "no such file";
  else if (std::filesystem::is_directory(status))
    why = "it is a directory";
  std::ifstream in;
  if (why.empty()) {
    in.open(path, std::ios::binary);
    if (!in) why = "cannot open it for reading";
  }
  if (!why.empty()) fail(fmt::format("cannot read config '{}': {}", path.string(), why));
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) fail(fmt::format("cannot read config '{}': read error", path.string()));
  return from_string(text.str(), path.string());
}

ConfigReader ConfigReader::from_string(std::string_view toml_text, std::string source_name) {
  auto impl = std::make_unique<Impl>();
  auto parsed = parse_toml(toml_text, source_name);
  if (auto* bad = std::get_if<TomlFailure>(&parsed))
    fail(fmt::format("cannot parse {}:{}:{}: {}", source_name, bad->line, bad->column, bad->what));
  impl->root = std::move(std::get<toml::table>(parsed));
  impl->source = std::move(source_name);
  return ConfigReader(std::move(impl));
}

void ConfigReader::apply_override(std::string_view assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string_view::npos)
    fail(fmt::format("--set '{}' must be key=value", assignment));
  if (!valid_utf8(assignment)) fail("--set: the assignment is not valid UTF-8 text");
  const std::string_view key = trim(assignment.substr(0, eq));
  const std::string_view text = trim(assignment.substr(eq + 1));
  if (key.empty()) fail(fmt::format("--set '{}' has an empty key", assignment));
  auto segs = split_key(key);
  for (auto& s : segs) {
    s = std::string(trim(s));
    if (s.empty()) fail(fmt::format("--set '{}': key '{}' has an empty part", assignment, key));
    const bool bare = std::all_of(s.begin(), s.end(), [](char c) {
      return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '-';
    });
    if (!bare)
      fail(fmt::format("--set '{}': key part '{}' may hold only letters, digits, '_' and '-'", assignment, s));
  }
  const std::string clean_key = join_key(segs, segs.size());

  // The value: TOML if it parses as a single value, else a bare word string.
  toml::table parsed;
  bool ok = false;
  std::string parse_error;
  if (text.find_first_of("\r\n") == std::string_view::npos) {
    auto result = parse_toml(std::string("v = ") + std::string(text), "--set");
    if (auto* bad = std::get_if<TomlFailure>(&result)) {
      parse_error = bad->what;
    } else {
      parsed = std::move(std::get<toml::table>(result));
      ok = parsed.size() == 1 && parsed.get("v");
    }
  }
  if (!ok) {
    if (!text.empty() && std::string_view("[{\"'").find(text.front()) != std::string_view::npos)
      fail(fmt::format("--set '{}': cannot parse the value: {}", assignment,
                       parse_error.empty() ? "not a single TOML value" : parse_error));
    parsed = toml::table{};
    parsed.insert("v", std::string(text));
  }
  const toml::node& value = *parsed.get("v");

  toml::node* cur = &impl_->root;
  for (std::size_t i = 0; i + 1 < segs.size(); ++i) {
    toml::node* next = nullptr;
    if (auto* t = cur->as_table()) {
      next = t->get(segs[i]);
      if (!next) next = put(*cur, segs[i], toml::table{});
    } else if (auto* a = cur->as_array()) {
      const auto idx = parse_index(segs[i]);
      if (!idx || *idx > a->size())
        fail(fmt::format("--set '{}': '{}' has {} elements, no index '{}'", assignment,
                         join_key(segs, i), a->size(), segs[i]));
      next = *idx == a->size() ? put(*cur, segs[i], toml::table{}) : a->get(*idx);
    }
    if (!next->is_table() && !next->is_array())
      fail(fmt::format("--set '{}': '{}' is {}, not a table", assignment, join_key(segs, i + 1),
                       describe(*next)));
    cur = next;
  }
  if (auto* a = cur->as_array()) {
    const auto idx = parse_index(segs.back());
    if (!idx || *idx > a->size())
      fail(fmt::format("--set '{}': '{}' has {} elements, no index '{}'", assignment,
                       join_key(segs, segs.size() - 1), a->size(), segs.back()));
  }
  value.visit([&](const auto& v) { put(*cur, segs.back(), v); });
  impl_->overridden.push_back(clean_key);
}

double ConfigReader::get_double(std::string_view key, double def, Range r, std::string_view unit) {
  auto v = get_optional_double(key, r, unit);
  if (v) return *v;
  if (std::isfinite(def)) impl_->record(key, def);
  return def;
}

std::optional<double> ConfigReader::get_optional_double(std::string_view key, Range r, std::string_view unit) {
  impl_->mark_known(key);
  const toml::node* n = impl_->find(key);
  if (!n) return std::nullopt;
  const double v = to_double(key, *n, unit);
  check_range(key, v, r, unit);
  impl_->record(key, v);
  return v;
}

std::int64_t ConfigReader::get_int(std::string_view key, std::int64_t def, Range r, std::string_view unit) {
  impl_->mark_known(key);
  const toml::node* n = impl_->find(key);
  std::int64_t v = def;
  if (n) {
    v = to_int(key, *n);
    check_range(key, static_cast<double>(v), r, unit);
  }
  impl_->record(key, v);
  return v;
}

bool ConfigReader::get_bool(std::string_view key, bool def) {
  impl_->mark_known(key);
  const toml::node* n = impl_->find(key);
  bool v = def;
  if (n) {
    const auto* b = n->as_boolean();
    if (!b) fail(fmt::format("{} must be true or false, got {}", key, describe(*n)));
    v = b->get();
  }
  impl_->record(key, v);
  return v;
}

std::string ConfigReader::get_string(std::string_view key, std::string def,
                                     std::span<const std::string_view> allowed) {
  impl_->mark_known(key);
  const toml::node* n = impl_->find(key);
  std::string v = std::move(def);
  if (n) {
    const auto* s = n->as_string();
    if (!s) fail(fmt::format("{} must be a string, got {}", key, describe(*n)));
    v = s->get();
    if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), v) == allowed.end()) {
      std::string list;
      for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      fail(fmt::format("{} = {} is not allowed: choose one of {}", key, quote_string(v), list));
    }
  }
  impl_->record(key, v);
  return v;
}

std::vector<double> ConfigReader::get_double_array(std::string_view key, std::vector<double> def,
                                                   Range r) {
  impl_->mark_known(key);
  const toml::node* n = impl_->find(key);
  if (!n) {
    if (std::all_of(def.begin(), def.end(), [](double d) { return std::isfinite(d); }))
      impl_->record(key, def);
    return def;
  }
  const auto& arr = to_array(key, *n, "an array of numbers");
  std::vector<double> out;
  out.reserve(arr.size());
  for (std::size_t i = 0; i < arr.size(); ++i) {
    const std::string elem = fmt::format("{}[{}]", key, i);
    out.push_back(to_double(elem, *arr.get(i)));
    check_range(elem, out.back(), r);
  }
  impl_->record(key, out);
  return out;
}

std::vector<std::int64_t> ConfigReader::get_int_array(std::string_view key,
                                                      std::vector<std::int64_t> def, Range r) {
  impl_->mark_known(key);
  const toml::node* n = impl_->find(key);
  if (!n) {
    impl_->record(key, def);
    return def;
  }
  const auto& arr = to_array(key, *n, "an array of integers");
  std::vector<std::int64_t> out;
  out.reserve(arr.size());
  for (std::size_t i = 0; i < arr.size(); ++i) {
    const std::string elem = fmt::format("{}[{}]", key, i);
    out.push_back(to_int(elem, *arr.get(i)));
    check_range(elem, static_cast<double>(out.back()), r);
  }
  impl_->record(key, out);
  return out;
}

bool ConfigReader::has(std::string_view key) const { return impl_->find(key) != nullptr; }

std::vector<std::string> ConfigReader::child_tables(std::string_view key) const {
  const toml::node* n = key.empty() ? &impl_->root : impl_->find(key);
  std::vector<std::string> names;
  if (!n) return names;
  const auto* t = n->as_table();
  if (!t) fail(fmt::format("{} must be a table, got {}", key, describe(*n)));
  for (const auto& [k, v] : *t) {
    if (!v.is_table()) continue;
    names.emplace_back(k.str());
    impl_->structural_tables.insert(key.empty() ? names.back()
                                                : std::string(key) + "." + names.back());
  }
  return names;
}

std::size_t ConfigReader::array_size(std::string_view key) const {
  const toml::node* n = impl_->find(key);
  if (!n) return 0;
  const auto* a = n->as_array();
  if (!a || (!a->empty() && !is_array_of_tables(*n)))
    fail(fmt::format("{} must be an array of tables ([[{}]]), got {}", key, key, describe(*n)));
  impl_->array_sizes.insert_or_assign(std::string(key), a->size());
  return a->size();
}

void ConfigReader::declare(std::string_view key) {
  if (std::find(impl_->declared.begin(), impl_->declared.end(), key) == impl_->declared.end())
    impl_->declared.emplace_back(key);
}

void ConfigReader::check_unknown_keys() const {
  std::vector<std::string> unknown;
  impl_->collect_unknown(impl_->root, "", unknown);
  if (unknown.empty()) return;
  if (unknown.size() == 1) fail(impl_->unknown_message(unknown.front()));
  std::string msg = fmt::format("{} unknown keys:", unknown.size());
  for (const auto& k : unknown) msg += "\n  " + impl_->unknown_message(k);
  fail(msg);
}

std::string ConfigReader::resolved_toml() const {
  const Impl& im = *impl_;
  toml::table out;
  // Declared subtrees verbatim, then the structure queried, then the values read.
  for (const auto& d : im.declared) {
    const auto segs = split_key(d);
    const toml::node* src = find_node(im.root, segs, segs.size());
    if (!src) continue;
    if (segs.empty()) {
      out = im.root;
      continue;
    }
    auto& parent = im.ensure(out, segs, segs.size() - 1);
    src->visit([&](const auto& v) { put(parent, segs.back(), v); });
  }
  for (const auto& k : im.structural_tables) {
    const auto segs = split_key(k);
    im.ensure(out, segs, segs.size());
  }
  for (const auto& [k, size] : im.array_sizes) {
    if (size == 0) continue;
    const auto segs = split_key(k);
    auto& arr = im.ensure(out, segs, segs.size());
    if (auto* a = arr.as_array())
      while (a->size() < size) a->push_back(toml::table{});
  }
  for (const auto& [k, value] : im.resolved) {
    const auto segs = split_key(k);
    auto& parent = im.ensure(out, segs, segs.size() - 1);
    std::visit(
        [&](const auto& v) {
          using T = std::decay_t<decltype(v)>;
          if constexpr (std::is_same_v<T, std::vector<double>> ||
                        std::is_same_v<T, std::vector<std::int64_t>>) {
            toml::array a;
            for (const auto& e : v) a.push_back(e);
            put(parent, segs.back(), std::move(a));
          } else {
            put(parent, segs.back(), v);
          }
        },
        value);
  }
  std::string text = fmt::format(
      "# Resolved configuration of {}: every value read, with defaults filled in.\n", im.source);
  std::string body;
  emit_table(body, out, "");
  if (!body.empty()) text += '\n' + body;
  return text;
}

}  // namespace flexdem
