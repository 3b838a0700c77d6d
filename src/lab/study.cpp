#include "lab/study.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <toml++/toml.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "core/types.hpp"
#include "io/atomic_file.hpp"
#include "io/config_reader.hpp"
#include "io/csv.hpp"
#include "lab/config_schema.hpp"

extern char** environ;

namespace flexdem {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr std::array<std::string_view, 6> kStudyKeys{"name", "vary", "values", "also", "share_specimen",
                                                     "plot_strains"};

[[noreturn]] void fail(const std::string& what) { throw InputError("config error: " + what); }

/// A TOML value as the text of a --set override ("\"rigid\"", "200000.0", "[5, 10]").
std::string toml_text(const toml::node& n) {
  std::ostringstream os;
  n.visit([&](const auto& v) {
    using T = std::decay_t<decltype(v)>;
    if constexpr (std::is_same_v<T, toml::value<double>>) {
      // shortest text that reads back to the same double, and still a float for TOML
      std::string s = fmt::format("{}", v.get());
      if (std::isfinite(v.get()) && s.find_first_of(".eE") == std::string::npos) s += ".0";
      os << s;
    } else {
      os << v;
    }
  });
  return os.str();
}

/// A value as part of a folder name: strings bare, numbers short (2e5 -> 200000).
std::string value_label(const toml::node& n) {
  if (const auto* s = n.as_string()) return s->get();
  if (const auto* i = n.as_integer()) return std::to_string(i->get());
  if (const auto* d = n.as_floating_point()) {
    const double v = d->get();
    if (std::abs(v) < 1e15 && v == std::floor(v)) return fmt::format("{}", static_cast<long long>(v));
    return fmt::format("{:g}", v);
  }
  if (const auto* b = n.as_boolean()) return b->get() ? "true" : "false";
  return toml_text(n);
}

std::string last_segment(const std::string& key) {
  const auto dot = key.rfind('.');
  return dot == std::string::npos ? key : key.substr(dot + 1);
}

/// Folder-safe: letters, digits and . _ + - kept, everything else '-'.
std::string sanitize(std::string s) {
  for (char& c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '+' || c == '-')) c = '-';
  return s;
}

/// Inline tables of `also` as dotted key -> value: quoted keys ("test.boundary") and nested
/// tables (test.boundary unquoted) both work.
void flatten(const toml::table& t, const std::string& prefix, std::vector<std::pair<std::string, const toml::node*>>& out) {
  for (const auto& [k, v] : t) {
    const std::string key = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const auto* sub = v.as_table()) flatten(*sub, key, out);
    else out.emplace_back(key, &v);
  }
}

std::string override_key(const std::string& assignment) { return assignment.substr(0, assignment.find('=')); }

/// Keys whose value changes the prepared specimen itself (not only its consolidation).
bool shapes_specimen(const std::string& key) {
  return key.starts_with("specimen.") || key == "run.seed" || key == "run.dimension";
}

/// resolved_toml() without the [study] tables: a case's config is the base plus its overrides.
std::string strip_study(const std::string& resolved) {
  std::istringstream in(resolved);
  std::string line, out;
  bool skipping = false;
  while (std::getline(in, line)) {
    if (line.starts_with("#")) continue;
    if (line.starts_with("[")) {
      std::string name = line;
      name.erase(0, name.find_first_not_of('['));
      if (const auto end = name.find(']'); end != std::string::npos) name.resize(end);
      skipping = name == "study" || name.starts_with("study.");
    }
    if (!skipping) out += line + "\n";
  }
  while (out.starts_with("\n")) out.erase(0, 1);
  return out;
}

struct CaseCheck {
  std::string input_toml;
  std::string specimen_in;
  int dimension = 2;
};

CaseCheck check_case(const fs::path& config, const std::string& name, const std::vector<std::string>& overrides) {
  try {
    auto cfg = ConfigReader::from_file(config);
    for (const auto& o : overrides) cfg.apply_override(o);
    const CompressionSpec spec = read_compression_spec(cfg);
    cfg.check_unknown_keys();
    std::string header = fmt::format("# flexdem study case '{}': {}", name, config.string());
    for (const auto& o : overrides) header += "\n#   --set " + o;
    return {header + "\n\n" + strip_study(cfg.resolved_toml()), spec.specimen_in.string(), spec.dimension};
  } catch (const InputError& e) {
    throw InputError(fmt::format("study case '{}': {}", name, e.what()));
  }
}

// ---- a flat JSON object ----------------------------------------------------------------------------

struct JsonScanner {
  const std::string& s;
  std::size_t i = 0;
  void ws() {
    while (i < s.size() && std::isspace(static_cast<unsigned char>(s[i]))) ++i;
  }
  bool eat(char c) {
    ws();
    if (i < s.size() && s[i] == c) {
      ++i;
      return true;
    }
    return false;
  }
  std::string string() {
    std::string out;
    if (!eat('"')) throw std::runtime_error("string expected");
    while (i < s.size() && s[i] != '"') {
      char c = s[i++];
      if (c == '\\' && i < s.size()) {
        const char e = s[i++];
        switch (e) {
          case 'n': c = '\n'; break;
          case 't': c = '\t'; break;
          case 'r': c = '\r'; break;
          case 'b': c = '\b'; break;
          case 'f': c = '\f'; break;
          case 'u': i = std::min(s.size(), i + 4); c = '?'; break;
          default: c = e;
        }
      }
      out += c;
    }
    if (i >= s.size()) throw std::runtime_error("unterminated string");
    ++i;
    return out;
  }
  /// A value as text; nested arrays/objects skipped (returned empty).
  std::optional<std::string> value() {
    ws();
    if (i >= s.size()) throw std::runtime_error("value expected");
    if (s[i] == '"') return string();
    if (s[i] == '[' || s[i] == '{') {
      int depth = 0;
      bool in_string = false;
      for (; i < s.size(); ++i) {
        const char c = s[i];
        if (in_string) {
          if (c == '\\') ++i;
          else if (c == '"') in_string = false;
        } else if (c == '"') {
          in_string = true;
        } else if (c == '[' || c == '{') {
          ++depth;
        } else if ((c == ']' || c == '}') && --depth == 0) {
          ++i;
          break;
        }
      }
      return std::nullopt;
    }
    const std::size_t start = i;
    while (i < s.size() && s[i] != ',' && s[i] != '}' && !std::isspace(static_cast<unsigned char>(s[i]))) ++i;
    return s.substr(start, i - start);
  }
};

// ---- report ----------------------------------------------------------------------------------------

using Summary = std::map<std::string, std::string>;

std::optional<double> number(const Summary& s, const std::string& key) {
  const auto it = s.find(key);
  if (it == s.end()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(it->second.c_str(), &end);
  if (end == it->second.c_str()) return std::nullopt;
  return v;
}

std::string fmt_num(const Summary& s, const std::string& key, double scale, int digits) {
  const auto v = number(s, key);
  return v ? fmt::format("{:.{}f}", *v * scale, digits) : "–";
}

std::string text(const Summary& s, const std::string& key) {
  const auto it = s.find(key);
  return it == s.end() ? "–" : it->second;
}

std::string status_name(CaseStatus st) {
  switch (st) {
    case CaseStatus::Done: return "ran";
    case CaseStatus::Skipped: return "skipped (finished earlier)";
    case CaseStatus::Failed: return "FAILED";
  }
  return "?";
}

std::string layers_text(const Summary& s) {
  if (text(s, "boundary") == "rigid") return "– (rigid)";
  if (text(s, "dimension") == "3") return fmt::format("{} (N_p {})", text(s, "layers"), text(s, "nodes_per_ring"));
  return text(s, "layers");
}

std::string last_line(const fs::path& file) {
  std::ifstream in(file);
  std::string line, last;
  while (std::getline(in, line)) {
    const auto cr = line.rfind('\r');
    if (cr != std::string::npos) line = line.substr(cr + 1);
    if (line.find_first_not_of(" \t") != std::string::npos) last = line;
  }
  return last;
}

std::string join(const std::vector<std::string>& v, std::string_view sep) {
  std::string out;
  for (const auto& x : v) out += (out.empty() ? "" : std::string(sep)) + x;
  return out;
}

constexpr std::array<std::pair<std::string_view, std::string_view>, 10> kPlots{{
    {"stress_strain.png", "Deviatoric stress and volumetric strain (Figs. 18, 21, 23)"},
    {"confining_pressure.png", "Mean confining pressure on the lateral boundary"},
    {"piece_pressure_std.png", "Mean and standard deviation of the pressure across boundary pieces (Table 2)"},
    {"piece_pressure.png", "Pressure on every boundary piece"},
    {"pressure_profile.png", "Pressure profile along the height, start and end (Figs. 13-14)"},
    {"boundary_shape.png", "Boundary shape at chosen strains (Figs. 15-16)"},
    {"boundary_final.png", "Boundary at the end of shearing, every case"},
    {"rotation.png", "Particle rotation during shearing (Figs. 20, 24)"},
    {"displacement.png", "Particle displacement during shearing (Fig. 22)"},
    {"coordination.png", "Coordination number"},
}};

}  // namespace

// ---- plan ------------------------------------------------------------------------------------------

StudyPlan read_study(const fs::path& config, const fs::path& out_dir) {
  (void)ConfigReader::from_file(config);  // the file's own errors first, with line and column
  toml::table root;
  try {
    root = toml::parse_file(config.string());
  } catch (const toml::parse_error& e) {
    fail(fmt::format("cannot parse '{}': {}", config.string(), e.description()));
  }
  const toml::table* st = root["study"].as_table();
  if (!st)
    fail(fmt::format("'{}' has no [study] table: flexdem study needs one (keys: name, vary, values, also, "
                     "share_specimen, plot_strains)",
                     config.string()));
  for (const auto& [k, v] : *st)
    if (std::find(kStudyKeys.begin(), kStudyKeys.end(), k.str()) == kStudyKeys.end())
      fail(fmt::format("study.{} is not a study key: the keys are {}", k.str(),
                       join(std::vector<std::string>(kStudyKeys.begin(), kStudyKeys.end()), ", ")));

  StudyPlan plan;
  plan.config = config;
  plan.name = config.stem().string();
  if (const auto* n = st->get("name")) {
    if (!n->is_string() || n->as_string()->get().empty()) fail("study.name must be a non-empty string");
    plan.name = n->as_string()->get();
  }
  if (sanitize(plan.name) != plan.name)
    fail(fmt::format("study.name = \"{}\": use letters, digits and . _ + - only (it names a folder)", plan.name));
  plan.dir = out_dir.empty() ? fs::path("runs") / plan.name : out_dir;

  // vary x values: the full product, the first key outermost
  std::vector<std::string> keys;
  std::vector<const toml::array*> lists;
  const toml::array* vary = st->get_as<toml::array>("vary");
  const toml::array* values = st->get_as<toml::array>("values");
  if (st->get("vary") && !vary) fail("study.vary must be an array of dotted keys, e.g. [\"test.layers\"]");
  if (st->get("values") && !values) fail("study.values must be an array of arrays, e.g. [[5, 10, 15]]");
  if (vary) {
    if (!values || values->size() != vary->size())
      fail(fmt::format("study.values must hold one list per key of study.vary ({} keys, {} lists)", vary->size(),
                       values ? values->size() : 0));
    for (std::size_t k = 0; k < vary->size(); ++k) {
      const auto* key = vary->get_as<std::string>(k);
      if (!key || key->get().empty() || key->get().find('=') != std::string::npos)
        fail(fmt::format("study.vary[{}] must be a dotted config key such as \"test.layers\"", k));
      const auto* list = values->get_as<toml::array>(k);
      if (!list || list->empty())
        fail(fmt::format("study.values[{}] must be a non-empty list of values for '{}'", k, key->get()));
      keys.push_back(key->get());
      lists.push_back(list);
    }
  } else if (values) {
    fail("study.values needs study.vary (the keys the values are for)");
  }

  struct Raw {
    std::string name;
    std::vector<std::string> overrides;
  };
  std::vector<Raw> raw;
  std::vector<std::size_t> idx(keys.size(), 0);
  for (bool more = true; more;) {
    Raw r;
    std::vector<std::string> parts;
    for (std::size_t k = 0; k < keys.size(); ++k) {
      const toml::node& v = *lists[k]->get(idx[k]);
      r.overrides.push_back(keys[k] + "=" + toml_text(v));
      parts.push_back(last_segment(keys[k]) + "-" + value_label(v));
    }
    r.name = parts.empty() ? "base" : sanitize(join(parts, "_"));
    raw.push_back(std::move(r));
    more = false;
    for (std::size_t k = keys.size(); k-- > 0;) {
      if (++idx[k] < lists[k]->size()) {
        more = true;
        break;
      }
      idx[k] = 0;
    }
  }
  if (const auto* also_node = st->get("also")) {
    const auto* also = also_node->as_array();
    if (!also) fail("study.also must be an array of tables, e.g. [{ name = \"rigid\", \"test.boundary\" = \"rigid\" }]");
    for (std::size_t k = 0; k < also->size(); ++k) {
      const auto* t = also->get_as<toml::table>(k);
      if (!t) fail(fmt::format("study.also[{}] must be a table of overrides, e.g. {{ \"test.boundary\" = \"rigid\" }}", k));
      Raw r;
      std::vector<std::pair<std::string, const toml::node*>> flat;
      flatten(*t, "", flat);
      std::vector<std::string> parts;
      for (const auto& [key, v] : flat) {
        if (key == "name") {
          if (!v->is_string() || v->as_string()->get().empty())
            fail(fmt::format("study.also[{}].name must be a non-empty string", k));
          r.name = v->as_string()->get();
          if (sanitize(r.name) != r.name || r.name.starts_with("_"))
            fail(fmt::format("study.also[{}].name = \"{}\": use letters, digits and . _ + - only, not starting "
                             "with _ (it names a folder)", k, r.name));
          continue;
        }
        if (v->is_table() || v->is_array_of_tables())
          fail(fmt::format("study.also[{}].{} must be a value", k, key));
        r.overrides.push_back(key + "=" + toml_text(*v));
        parts.push_back(last_segment(key) + "-" + value_label(*v));
      }
      if (r.name.empty()) r.name = parts.empty() ? "base" : sanitize(join(parts, "_"));
      raw.push_back(std::move(r));
    }
  }
  // unique folder names
  std::set<std::string> used;
  for (auto& r : raw) {
    std::string n = r.name;
    for (int k = 2; used.count(n); ++k) n = fmt::format("{}-{}", r.name, k);
    r.name = n;
    used.insert(n);
  }
  if (const auto* ps = st->get("plot_strains")) {
    const auto* a = ps->as_array();
    if (!a) fail("study.plot_strains must be an array of axial strains in percent, e.g. [0, 5, 10]");
    for (const auto& e : *a) {
      const auto v = e.value<double>();
      if (!v || !std::isfinite(*v) || *v < 0.0 || *v > 50.0)
        fail("study.plot_strains must hold axial strains in percent, in [0, 50]");
      plan.plot_strains.push_back(*v);
    }
  }
  bool share = true;
  if (const auto* s = st->get("share_specimen")) {
    if (!s->is_boolean()) fail("study.share_specimen must be true or false");
    share = s->as_boolean()->get();
  }

  // Check every case; group those that prepare their own specimen by what shapes it.
  std::vector<CaseCheck> checks;
  for (const auto& r : raw) checks.push_back(check_case(config, r.name, r.overrides));
  plan.dimension = checks.front().dimension;
  std::vector<StudyCase> prepare, cases;
  std::map<std::string, int> group_of;  // specimen signature -> index in `prepare`
  std::vector<int> source(raw.size(), -1);
  if (share) {
    for (std::size_t c = 0; c < raw.size(); ++c) {
      if (!checks[c].specimen_in.empty()) continue;  // the case names its own specimen file
      std::vector<std::string> sig;
      for (const auto& o : raw[c].overrides)
        if (shapes_specimen(override_key(o))) sig.push_back(o);
      const std::string key = join(sig, " ");
      auto it = group_of.find(key);
      if (it == group_of.end()) {
        StudyCase p;
        std::vector<std::string> parts;
        for (const auto& o : sig) parts.push_back(last_segment(override_key(o)) + "-" + o.substr(o.find('=') + 1));
        p.name = sanitize(sig.empty() ? "_specimen" : "_specimen_" + join(parts, "_"));
        p.prepare_only = true;
        // the base config consolidated inside rigid walls; shearing stops after a step
        p.overrides = sig;
        p.overrides.insert(p.overrides.end(), {"test.boundary=\"rigid\"", "test.target_strain=1e-6", "run.vtk=false"});
        p.input_toml = check_case(config, p.name, p.overrides).input_toml;
        it = group_of.emplace(key, static_cast<int>(prepare.size())).first;
        prepare.push_back(std::move(p));
      }
      source[c] = it->second;
    }
  }
  const fs::path abs_dir = fs::absolute(plan.dir).lexically_normal();
  for (std::size_t c = 0; c < raw.size(); ++c) {
    StudyCase sc;
    sc.name = raw[c].name;
    sc.overrides = raw[c].overrides;
    if (source[c] >= 0) {
      sc.specimen_source = source[c];
      const fs::path file = abs_dir / prepare[static_cast<std::size_t>(source[c])].name / "specimen.csv";
      sc.overrides.push_back("specimen.file=" + toml_text(toml::value<std::string>(file.string())));
      sc.input_toml = check_case(config, sc.name, sc.overrides).input_toml;
    } else {
      sc.input_toml = checks[c].input_toml;
    }
    cases.push_back(std::move(sc));
  }
  plan.cases = std::move(prepare);
  plan.cases.insert(plan.cases.end(), cases.begin(), cases.end());
  return plan;
}

// ---- running ---------------------------------------------------------------------------------------

StudyResult run_study(const StudyPlan& plan, const StudyOptions& opt) {
  StudyResult res;
  res.dir = plan.dir;
  const std::size_t n = plan.cases.size();
  res.outcomes.assign(n, CaseOutcome{});
  fs::create_directories(plan.dir);
  write_file_atomic(plan.dir / "study.toml", read_file(plan.config));
  const int jobs = std::max(1, opt.jobs);
  const auto say = [&](const std::string& line) {
    if (!opt.quiet) {
      fmt::print(stderr, "{}\n", line);
      std::fflush(stderr);
    }
  };
  std::size_t n_prep = 0;
  for (const auto& c : plan.cases) n_prep += c.prepare_only ? 1 : 0;
  say(fmt::format("study {}: {} cases{} in {}, {} at a time", plan.name, n - n_prep,
                  n_prep ? fmt::format(" (+{} specimen preparation)", n_prep) : "", plan.dir.string(), jobs));

  // threads per case: the cores shared among the jobs, unless the user chose
  std::vector<std::string> env;
  if (!std::getenv("OMP_NUM_THREADS")) {
    const unsigned hw = std::max(1u, std::thread::hardware_concurrency());
    env.push_back(fmt::format("OMP_NUM_THREADS={}", std::max(1u, hw / static_cast<unsigned>(jobs))));
  }

  enum class State { Pending, Running, Finished };
  std::vector<State> state(n, State::Pending);
  const auto ok = [&](std::size_t c) {
    return state[c] == State::Finished && res.outcomes[c].status != CaseStatus::Failed;
  };
  const auto label = [&](std::size_t c) {
    std::size_t k = 0;
    for (std::size_t j = 0; j <= c; ++j) k += plan.cases[j].prepare_only ? 0 : 1;
    return plan.cases[c].prepare_only ? std::string("specimen") : fmt::format("{}/{}", k, n - n_prep);
  };
  const auto result_line = [&](std::size_t c) {
    const Summary s = read_flat_json(plan.dir / plan.cases[c].name / "summary.json");
    if (plan.cases[c].prepare_only)
      return fmt::format("porosity {}", fmt_num(s, "porosity_after_consolidation", 1.0, 4));
    return fmt::format("peak q {} kPa at {}%, sigma3 {} kPa ({}%), {} escaped", fmt_num(s, "peak_q", 1e-3, 2),
                       fmt_num(s, "axial_strain_at_peak", 100.0, 2), fmt_num(s, "sigma3_mean_shear", 1e-3, 3),
                       fmt_num(s, "sigma3_mean_error", 100.0, 4), text(s, "escaped_particles"));
  };

  // finished earlier: skipped (a changed config is reported, the results kept)
  for (std::size_t c = 0; c < n; ++c) {
    const fs::path d = plan.dir / plan.cases[c].name;
    if (!fs::exists(d / "summary.json")) continue;
    state[c] = State::Finished;
    auto& o = res.outcomes[c];
    o.status = CaseStatus::Skipped;
    std::string old;
    try {
      old = read_file(d / "input.toml");
    } catch (const InputError&) {
    }
    if (old != plan.cases[c].input_toml)
      o.message = "its config changed since it ran: results kept; delete the folder to rerun it";
    ++res.skipped;
    say(fmt::format("skip   [{}] {}: finished earlier{}", label(c), plan.cases[c].name,
                    o.message.empty() ? "" : " (" + o.message + ")"));
  }

  std::map<int, std::size_t> running;  // pid -> case
  std::vector<Clock::time_point> started(n);
  for (;;) {
    // start what is ready
    for (std::size_t c = 0; c < n && static_cast<int>(running.size()) < jobs; ++c) {
      if (state[c] != State::Pending) continue;
      const int src = plan.cases[c].specimen_source;
      if (src >= 0 && !ok(static_cast<std::size_t>(src))) continue;
      const fs::path d = plan.dir / plan.cases[c].name;
      std::error_code ec;
      fs::remove_all(d, ec);  // an interrupted run: start afresh
      fs::create_directories(d);
      write_file_atomic(d / "input.toml", plan.cases[c].input_toml);
      const std::vector<std::string> argv{opt.executable.string(), "run", (d / "input.toml").string(), "-o",
                                          d.string(), "--no-plot"};
      try {
        const int pid = start_process(argv, d / "console.txt", env);
        running[pid] = c;
        state[c] = State::Running;
        started[c] = Clock::now();
        say(fmt::format("start  [{}] {}", label(c), plan.cases[c].name));
      } catch (const std::exception& e) {
        state[c] = State::Finished;
        res.outcomes[c].message = e.what();
        ++res.failed;
        say(fmt::format("FAILED [{}] {}: {}", label(c), plan.cases[c].name, e.what()));
      }
    }
    // cases whose specimen failed cannot run
    for (std::size_t c = 0; c < n; ++c) {
      const int src = plan.cases[c].specimen_source;
      if (state[c] == State::Pending && src >= 0 && state[static_cast<std::size_t>(src)] == State::Finished &&
          !ok(static_cast<std::size_t>(src))) {
        state[c] = State::Finished;
        res.outcomes[c].message = fmt::format("its specimen ({}) failed", plan.cases[static_cast<std::size_t>(src)].name);
        ++res.failed;
        say(fmt::format("FAILED [{}] {}: {}", label(c), plan.cases[c].name, res.outcomes[c].message));
      }
    }
    if (running.empty()) break;
    int status = 0;
    const int pid = ::waitpid(-1, &status, 0);
    if (pid < 0) {
      if (errno == EINTR) continue;
      throw std::runtime_error(fmt::format("study: waitpid failed: {}", std::strerror(errno)));
    }
    const auto it = running.find(pid);
    if (it == running.end()) continue;
    const std::size_t c = it->second;
    running.erase(it);
    state[c] = State::Finished;
    auto& o = res.outcomes[c];
    o.seconds = std::chrono::duration<double>(Clock::now() - started[c]).count();
    const int code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    const fs::path d = plan.dir / plan.cases[c].name;
    if (code == 0 && fs::exists(d / "summary.json")) {
      o.status = CaseStatus::Done;
      ++res.ran;
      say(fmt::format("done   [{}] {} in {:.1f} s: {}", label(c), plan.cases[c].name, o.seconds, result_line(c)));
    } else {
      o.status = CaseStatus::Failed;
      o.message = fmt::format("exit code {}: {}", code, last_line(d / "console.txt"));
      ++res.failed;
      say(fmt::format("FAILED [{}] {} after {:.1f} s, {} (see {})", label(c), plan.cases[c].name, o.seconds,
                      o.message, (d / "console.txt").string()));
    }
  }

  // plots of every finished case, overlaid
  std::vector<fs::path> done;
  for (std::size_t c = 0; c < n; ++c)
    if (!plan.cases[c].prepare_only && res.outcomes[c].status != CaseStatus::Failed)
      done.push_back(plan.dir / plan.cases[c].name);
  std::vector<std::string> pngs;
  if (opt.plots && opt.plot_script && !done.empty()) {
    const fs::path out = plan.dir / "plots";
    fs::create_directories(out);
    int code = 1;
    try {
      code = run_plots(*opt.plot_script, done, out, plan.plot_strains, plan.dir / "plots.log");
    } catch (const std::exception&) {
    }
    res.plots_made = code == 0;
    say(code == 0 ? fmt::format("plots  {}", out.string())
                  : fmt::format("plots  incomplete (exit code {}): see {}", code, (plan.dir / "plots.log").string()));
  }

  // the plots made now, or earlier (--no-plot on a resumed study)
  for (const auto& [file, caption] : kPlots)
    if (fs::exists(plan.dir / "plots" / file)) pngs.push_back("plots/" + std::string(file));
  write_file_atomic(plan.dir / "report.md", study_report(plan, res.outcomes, pngs, jobs));
  CsvTable table({"case", "status", "dimension", "boundary", "layers", "nodes_per_ring", "n_particles",
                  "sigma3_target", "sigma3_mean_shear", "sigma3_mean_error", "sigma3_piece_mean_start",
                  "sigma3_piece_std_start", "sigma3_piece_mean_end", "sigma3_piece_std_end", "peak_q",
                  "axial_strain_at_peak", "final_axial_strain", "final_volumetric_strain", "escaped_particles",
                  "seconds_per_10k_steps", "steps", "wall_seconds"});
  for (std::size_t c = 0; c < n; ++c) {
    if (plan.cases[c].prepare_only) continue;
    const Summary s = read_flat_json(plan.dir / plan.cases[c].name / "summary.json");
    std::vector<std::string> row{plan.cases[c].name,
                                 res.outcomes[c].status == CaseStatus::Failed ? "failed"
                                 : res.outcomes[c].status == CaseStatus::Done ? "ran"
                                                                              : "skipped"};
    for (std::size_t k = 2; k < table.columns().size(); ++k) {
      const auto it = s.find(table.columns()[k]);
      row.push_back(it == s.end() ? "" : sanitize(it->second));
    }
    table.add_row(std::move(row));
  }
  table.write(plan.dir / "summary.csv");
  say(fmt::format("report {} ({} ran, {} skipped, {} failed)", (plan.dir / "report.md").string(), res.ran,
                  res.skipped, res.failed));
  return res;
}

std::string study_report(const StudyPlan& plan, const std::vector<CaseOutcome>& outcomes,
                         const std::vector<std::string>& plots, int jobs) {
  std::string md = fmt::format("# Study `{}`\n\n", plan.name);
  md += fmt::format("Base config `{}` (copied to `study.toml`), {}D. ", plan.config.string(), plan.dimension);
  std::vector<std::string> preps;
  for (const auto& c : plan.cases)
    if (c.prepare_only) preps.push_back("`" + c.name + "/specimen.csv`");
  if (!preps.empty())
    md += fmt::format("Every case loads the specimen {} (prepared once with the base config and consolidated at its "
                      "sigma3 inside rigid walls) and reconsolidates it at its own sigma3. ",
                      join(preps, ", "));
  md += fmt::format("Cases ran {} at a time, so the timings include that sharing of the cores.\n\n", std::max(1, jobs));

  // rigid cost baseline (Fig. 17: cost per step against N_l = 1)
  std::vector<double> rigid_cost;
  std::vector<Summary> sums(plan.cases.size());
  for (std::size_t c = 0; c < plan.cases.size(); ++c) {
    sums[c] = read_flat_json(plan.dir / plan.cases[c].name / "summary.json");
    if (!plan.cases[c].prepare_only && text(sums[c], "boundary") == "rigid")
      if (auto v = number(sums[c], "seconds_per_10k_steps")) rigid_cost.push_back(*v);
  }
  const double rigid = rigid_cost.empty() ? 0.0 : rigid_cost.front();

  md += "## Results\n\n";
  md += "Table 2 columns: pressure across the lateral boundary pieces in contact (2D: the right-hand side), mean ± "
        "standard deviation, at the start and the end of shearing. Strains in %, stresses in kPa; volumetric "
        "strain positive for contraction.\n\n";
  md += "| case | boundary | N_l | sigma3 | mean sigma3 in shear | error [%] | pieces at 0% | pieces at end | "
        "peak q | strain at peak | end strain | final vol. strain | escaped | s / 10k steps |";
  md += rigid > 0.0 ? " cost vs rigid |\n" : "\n";
  md += "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";
  md += rigid > 0.0 ? "---|\n" : "\n";
  for (std::size_t c = 0; c < plan.cases.size(); ++c) {
    if (plan.cases[c].prepare_only) continue;
    const Summary& s = sums[c];
    if (s.empty()) {
      md += fmt::format("| {} | {} |", plan.cases[c].name, status_name(outcomes[c].status));
      for (int k = 0; k < (rigid > 0.0 ? 13 : 12); ++k) md += " – |";
      md += "\n";
      continue;
    }
    std::string cost;
    if (rigid > 0.0) {
      const auto v = number(s, "seconds_per_10k_steps");
      cost = v ? fmt::format(" {:+.1f}% |", 100.0 * (*v / rigid - 1.0)) : " – |";
    }
    md += fmt::format("| {} | {} | {} | {} | {} | {} | {} ± {} | {} ± {} | {} | {} | {} | {} | {} | {} |{}\n",
                      plan.cases[c].name, text(s, "boundary"), layers_text(s), fmt_num(s, "sigma3_target", 1e-3, 1),
                      fmt_num(s, "sigma3_mean_shear", 1e-3, 3), fmt_num(s, "sigma3_mean_error", 100.0, 4),
                      fmt_num(s, "sigma3_piece_mean_start", 1e-3, 2), fmt_num(s, "sigma3_piece_std_start", 1e-3, 3),
                      fmt_num(s, "sigma3_piece_mean_end", 1e-3, 2), fmt_num(s, "sigma3_piece_std_end", 1e-3, 3),
                      fmt_num(s, "peak_q", 1e-3, 2), fmt_num(s, "axial_strain_at_peak", 100.0, 2),
                      fmt_num(s, "final_axial_strain", 100.0, 2), fmt_num(s, "final_volumetric_strain", 100.0, 3),
                      text(s, "escaped_particles"), fmt_num(s, "seconds_per_10k_steps", 1.0, 3), cost);
  }

  md += "\n## Cases\n\n| case | overrides of the base config | status | wall time [s] | note |\n|---|---|---|---|---|\n";
  for (std::size_t c = 0; c < plan.cases.size(); ++c) {
    const auto& sc = plan.cases[c];
    std::vector<std::string> ov;
    for (const auto& o : sc.overrides) {
      std::string t = o;
      std::replace(t.begin(), t.end(), '|', '/');
      ov.push_back("`" + t + "`");
    }
    const auto& o = outcomes[c];
    md += fmt::format("| [{}]({}/summary.txt){} | {} | {} | {} | {} |\n", sc.name, sc.name,
                      sc.prepare_only ? " (specimen)" : "", ov.empty() ? "(none)" : join(ov, " "),
                      status_name(o.status), o.seconds > 0 ? fmt::format("{:.1f}", o.seconds) : "–",
                      o.message.empty() ? "" : o.message);
  }

  md += "\n## Plots\n\n";
  if (plots.empty()) md += "No plots (`--no-plot`, no finished case, or matplotlib missing: see `plots.log`).\n";
  for (const auto& p : plots) {
    std::string caption(fs::path(p).stem().string());
    for (const auto& [file, cap] : kPlots)
      if (fs::path(p).filename() == file) caption = cap;
    md += fmt::format("### {}\n\n![{}]({})\n\n", caption, fs::path(p).stem().string(), p);
  }
  return md;
}

// ---- processes -------------------------------------------------------------------------------------

fs::path self_executable(const char* argv0) {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  if (!ec && !p.empty()) return p;
  return fs::absolute(argv0 ? argv0 : "flexdem");
}

std::optional<fs::path> find_plot_script(const fs::path& executable, const fs::path& fallback) {
  if (const char* env = std::getenv("FLEXDEM_PLOT_SCRIPT"); env && *env && fs::exists(env)) return fs::path(env);
  const fs::path dir = executable.parent_path();
  for (const fs::path rel : {"../share/flexdem/plot_run.py", "scripts/plot_run.py", "../scripts/plot_run.py",
                             "../../scripts/plot_run.py"}) {
    const fs::path p = (dir / rel).lexically_normal();
    if (fs::exists(p)) return p;
  }
  if (!fallback.empty()) {
    const fs::path p = fallback / "scripts" / "plot_run.py";
    if (fs::exists(p)) return p;
  }
  return std::nullopt;
}

std::string python_interpreter() {
  if (const char* env = std::getenv("FLEXDEM_PYTHON"); env && *env) return env;
  if (::access("/usr/bin/python3", X_OK) == 0) return "/usr/bin/python3";
  return "python3";
}

int start_process(const std::vector<std::string>& argv, const fs::path& output, const std::vector<std::string>& env) {
  if (argv.empty()) throw std::runtime_error("start_process: no command");
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  // the environment, with `env` replacing variables of the same name
  std::vector<std::string> vars;
  for (char** e = environ; e && *e; ++e) {
    const std::string v(*e);
    const std::string name = v.substr(0, v.find('='));
    if (std::none_of(env.begin(), env.end(), [&](const std::string& x) { return x.substr(0, x.find('=')) == name; }))
      vars.push_back(v);
  }
  vars.insert(vars.end(), env.begin(), env.end());
  std::vector<char*> envp;
  for (auto& v : vars) envp.push_back(v.data());
  envp.push_back(nullptr);

  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  const std::string out = output.string();
  if (!output.empty()) {
    posix_spawn_file_actions_addopen(&actions, 1, out.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&actions, 1, 2);
  }
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), envp.data());
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error(fmt::format("cannot start '{}': {}", argv[0], std::strerror(rc)));
  return static_cast<int>(pid);
}

int wait_process(int pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return 127;
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

int run_plots(const fs::path& script, const std::vector<fs::path>& runs, const fs::path& out,
              const std::vector<double>& strains, const fs::path& output) {
  std::vector<std::string> argv{python_interpreter(), script.string()};
  for (const auto& r : runs) argv.push_back(r.string());
  if (!out.empty()) argv.insert(argv.end(), {"--out", out.string()});
  if (!strains.empty()) {
    std::vector<std::string> s;
    for (double e : strains) s.push_back(fmt::format("{}", e));
    argv.insert(argv.end(), {"--strains", join(s, ",")});
  }
  return run_process(argv, output);
}

std::map<std::string, std::string> read_flat_json(const fs::path& file) {
  std::map<std::string, std::string> out;
  std::string s;
  try {
    s = read_file(file);
  } catch (const std::exception&) {
    return out;
  }
  JsonScanner j{s};
  try {
    if (!j.eat('{')) return {};
    if (j.eat('}')) return out;
    do {
      const std::string key = j.string();
      if (!j.eat(':')) return {};
      if (auto v = j.value()) out[key] = *v;
    } while (j.eat(','));
    if (!j.eat('}')) return {};
  } catch (const std::exception&) {
    return {};
  }
  return out;
}

}  // namespace flexdem
