#include "io/config_reader.hpp"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <toml++/toml.h>

namespace flexdem {
namespace {

::testing::AssertionResult Contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "'" << text << "' does not contain '" << part << "'";
}

/// The message of the InputError thrown by `f`, or a failure if none is.
std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "expected an InputError";
  return {};
}

constexpr std::array<std::string_view, 2> kBoundaries{"rigid", "flexible"};

TEST(ConfigReader, ReturnsTheDefaultWhenAKeyIsAbsent) {
  auto cfg = ConfigReader::from_string("[material]\nkn = 1e8\n");
  EXPECT_DOUBLE_EQ(cfg.get_double("material.ks", 2.5), 2.5);
  EXPECT_EQ(cfg.get_int("run.steps", 1000), 1000);
  EXPECT_TRUE(cfg.get_bool("run.verbose", true));
  EXPECT_EQ(cfg.get_string("test.boundary", "rigid", kBoundaries), "rigid");
  EXPECT_EQ(cfg.get_double_array("test.sizes", {1.0, 2.0}), (std::vector<double>{1.0, 2.0}));
  EXPECT_EQ(cfg.get_int_array("test.counts", {3}), (std::vector<std::int64_t>{3}));
  EXPECT_FALSE(cfg.get_optional_double("material.damping").has_value());
  EXPECT_DOUBLE_EQ(cfg.get_double("material.kn", 1.0), 1e8);
  EXPECT_NO_THROW(cfg.check_unknown_keys());
}

TEST(ConfigReader, ReadsEveryTypeFromTheFile) {
  auto cfg = ConfigReader::from_string(R"(
[run]
steps = 500
verbose = false
name = "shear"
[test]
sizes = [0.5, 1, 2.5]
counts = [5, 10]
)");
  EXPECT_EQ(cfg.get_int("run.steps", 0), 500);
  EXPECT_FALSE(cfg.get_bool("run.verbose", true));
  EXPECT_EQ(cfg.get_string("run.name", ""), "shear");
  EXPECT_EQ(cfg.get_double_array("test.sizes", {}), (std::vector<double>{0.5, 1.0, 2.5}));
  EXPECT_EQ(cfg.get_int_array("test.counts", {}), (std::vector<std::int64_t>{5, 10}));
  EXPECT_TRUE(cfg.has("run.steps"));
  EXPECT_FALSE(cfg.has("run.stops"));
  EXPECT_NO_THROW(cfg.check_unknown_keys());
}

TEST(ConfigReader, AcceptsAnIntegerWhereADoubleIsAsked) {
  auto cfg = ConfigReader::from_string("kn = 100000000\n");
  EXPECT_DOUBLE_EQ(cfg.get_double("kn", 0.0), 1e8);
}

TEST(ConfigReader, AcceptsAnIntegralDoubleWhereAnIntegerIsAskedButNotAFraction) {
  auto cfg = ConfigReader::from_string("[run]\nsteps = 1e4\nsubsteps = 1.5\n");
  EXPECT_EQ(cfg.get_int("run.steps", 0), 10000);
  EXPECT_EQ(error_of([&] { cfg.get_int("run.substeps", 1); }),
            "config error: run.substeps must be an integer, got 1.5");
}

TEST(ConfigReader, WrongTypeMessageNamesTheKeyAndTheValue) {
  auto cfg = ConfigReader::from_string(R"(
[run]
steps = "ten"
verbose = "yes"
name = 5
dt = "small"
sizes = 3
[run.table]
x = 1
)");
  EXPECT_EQ(error_of([&] { cfg.get_int("run.steps", 1); }),
            "config error: run.steps must be an integer, got \"ten\"");
  EXPECT_EQ(error_of([&] { cfg.get_bool("run.verbose", false); }),
            "config error: run.verbose must be true or false, got \"yes\"");
  EXPECT_EQ(error_of([&] { cfg.get_string("run.name", ""); }),
            "config error: run.name must be a string, got 5");
  EXPECT_EQ(error_of([&] { cfg.get_double("run.dt", 1.0); }),
            "config error: run.dt must be a number, got \"small\"");
  EXPECT_EQ(error_of([&] { cfg.get_double("run.table", 1.0); }),
            "config error: run.table must be a number, got a table");
  EXPECT_EQ(error_of([&] { cfg.get_double_array("run.sizes", {}); }),
            "config error: run.sizes must be an array of numbers, got 3");
}

TEST(ConfigReader, OutOfRangeNamesTheKeyAndTheBound) {
  auto cfg = ConfigReader::from_string(R"(
[material]
kn = -5
friction = 1.5
restitution = 1
[run]
steps = 0
)");
  EXPECT_EQ(error_of([&] { cfg.get_double("material.kn", 1.0, Range::positive()); }),
            "config error: material.kn = -5 is out of range: must be > 0");
  EXPECT_EQ(error_of([&] { cfg.get_double("material.friction", 0.5, Range::closed(0, 1)); }),
            "config error: material.friction = 1.5 is out of range: must be >= 0 and <= 1");
  EXPECT_EQ(error_of([&] {
              cfg.get_double("material.restitution", 0.5, Range{.max = 1.0, .max_exclusive = true});
            }),
            "config error: material.restitution = 1 is out of range: must be < 1");
  EXPECT_EQ(error_of([&] { cfg.get_int("run.steps", 1, Range::at_least(1)); }),
            "config error: run.steps = 0 is out of range: must be >= 1");
  EXPECT_EQ(error_of([&] { cfg.get_optional_double("material.kn", Range::non_negative()); }),
            "config error: material.kn = -5 is out of range: must be >= 0");
  // In range: fine.
  EXPECT_DOUBLE_EQ(cfg.get_double("material.friction", 0.5, Range::closed(0, 2)), 1.5);
}

TEST(ConfigReader, NanAndInfinityAreAlwaysOutOfRange) {
  auto cfg = ConfigReader::from_string("a = nan\nb = inf\nc = -inf\n");
  EXPECT_EQ(error_of([&] { cfg.get_double("a", 1.0); }),
            "config error: a = nan is out of range: must be a finite number");
  EXPECT_EQ(error_of([&] { cfg.get_double("b", 1.0, Range::positive()); }),
            "config error: b = inf is out of range: must be > 0");
  EXPECT_EQ(error_of([&] { cfg.get_double("c", 1.0, Range{.max = 0.0}); }),
            "config error: c = -inf is out of range: must be <= 0");
}

TEST(ConfigReader, StringOutsideTheAllowedChoicesListsTheChoices) {
  auto cfg = ConfigReader::from_string("[test]\nboundary = \"rigd\"\n");
  EXPECT_EQ(error_of([&] { cfg.get_string("test.boundary", "rigid", kBoundaries); }),
            "config error: test.boundary = \"rigd\" is not allowed: choose one of rigid, flexible");
  EXPECT_EQ(cfg.get_string("test.boundary", "rigid"), "rigd");  // no choices: any string
}

TEST(ConfigReader, ArrayElementErrorsNameTheIndex) {
  auto cfg = ConfigReader::from_string("sizes = [1.0, -2.0]\ncounts = [1, 2.5]\nmixed = [1, \"x\"]\n");
  EXPECT_EQ(error_of([&] { cfg.get_double_array("sizes", {}, Range::positive()); }),
            "config error: sizes[1] = -2 is out of range: must be > 0");
  EXPECT_EQ(error_of([&] { cfg.get_int_array("counts", {}); }),
            "config error: counts[1] must be an integer, got 2.5");
  EXPECT_EQ(error_of([&] { cfg.get_double_array("mixed", {}); }),
            "config error: mixed[1] must be a number, got \"x\"");
}

TEST(ConfigReader, UnknownKeyIsDetectedAndNamedWithTheKnownKeysOfItsTable) {
  auto cfg = ConfigReader::from_string("[material]\nkn = 1e8\nkn_typo = 3\n", "config.toml");
  cfg.get_double("material.kn", 1.0);
  cfg.get_double("material.ks", 1.0);
  cfg.get_double("material.friction", 0.5);
  EXPECT_EQ(error_of([&] { cfg.check_unknown_keys(); }),
            "config error: unknown key 'material.kn_typo' in config.toml "
            "(known keys in [material]: kn, ks, friction)");
}

TEST(ConfigReader, EveryUnknownKeyIsListedWithASuggestion) {
  auto cfg = ConfigReader::from_string(R"(
[materail]
kn = 1
[run]
stesp = 10
)", "config.toml");
  cfg.get_double("material.kn", 1.0);
  cfg.get_int("run.steps", 1);
  const std::string msg = error_of([&] { cfg.check_unknown_keys(); });
  EXPECT_TRUE(Contains(msg, "2 unknown keys"));
  EXPECT_TRUE(Contains(msg, "unknown key 'materail.kn' in config.toml (known top-level keys: "
                             "material, run); did you mean 'material'?"));
  EXPECT_TRUE(Contains(msg, "unknown key 'run.stesp' in config.toml (known keys in [run]: "
                             "steps); did you mean 'run.steps'?"));
}

TEST(ConfigReader, DeclaredKeysAndTablesAreNotUnknown) {
  auto cfg = ConfigReader::from_string(R"(
note = "free text"
[study]
a = 1
[study.sweep]
b = [1, 2]
)");
  cfg.declare("study");
  cfg.declare("note");
  EXPECT_NO_THROW(cfg.check_unknown_keys());
}

TEST(ConfigReader, ArraysOfTablesAreAddressedByIndex) {
  auto cfg = ConfigReader::from_string(R"(
[[walls]]
kind = "plane"
normal = [0, 0, 1]
[[walls]]
kind = "segment"
typo = 1
)", "walls.toml");
  ASSERT_EQ(cfg.array_size("walls"), 2u);
  EXPECT_EQ(cfg.array_size("absent"), 0u);
  EXPECT_EQ(cfg.get_string("walls.0.kind", ""), "plane");
  EXPECT_EQ(cfg.get_double_array("walls.0.normal", {}), (std::vector<double>{0, 0, 1}));
  EXPECT_EQ(cfg.get_string("walls.1.kind", ""), "segment");
  EXPECT_EQ(cfg.get_double_array("walls.1.normal", {1, 0, 0}), (std::vector<double>{1, 0, 0}));
  EXPECT_EQ(error_of([&] { cfg.check_unknown_keys(); }),
            "config error: unknown key 'walls.1.typo' in walls.toml "
            "(known keys in [walls.1]: kind, normal)");
  EXPECT_EQ(error_of([&] { cfg.array_size("walls.0.kind"); }),
            "config error: walls.0.kind must be an array of tables ([[walls.0.kind]]), got \"plane\"");
}

TEST(ConfigReader, AnEmptyArrayOfTablesIsKnownOnceItsSizeIsAsked) {
  auto cfg = ConfigReader::from_string("walls = []\nsizes = []\n");
  EXPECT_EQ(cfg.array_size("walls"), 0u);
  EXPECT_EQ(error_of([&] { cfg.check_unknown_keys(); }),
            "config error: unknown key 'sizes' in <string> (known top-level keys: walls)");
}

TEST(ConfigReader, ChildTablesListsTheSubTables) {
  auto cfg = ConfigReader::from_string(R"(
x = 1
[materials.steel]
kn = 1
[materials.glass]
kn = 2
)");
  EXPECT_EQ(cfg.child_tables("materials"), (std::vector<std::string>{"glass", "steel"}));
  EXPECT_EQ(cfg.child_tables(""), (std::vector<std::string>{"materials"}));
  EXPECT_TRUE(cfg.child_tables("nothing").empty());
  EXPECT_EQ(error_of([&] { (void)cfg.child_tables("x"); }),
            "config error: x must be a table, got 1");
}

TEST(ConfigReader, OverridesTakePrecedence) {
  auto cfg = ConfigReader::from_string(R"(
[material]
kn = 1e6
[test]
boundary = "flexible"
sizes = [1]
[run]
steps = 10
verbose = false
[[walls]]
kind = "plane"
)");
  cfg.apply_override("material.kn=1e8");
  cfg.apply_override("test.boundary=\"rigid\"");
  cfg.apply_override("run.steps = 1000");
  cfg.apply_override("run.verbose=true");
  cfg.apply_override("test.sizes=[5,10]");
  cfg.apply_override("output.dir=runs/a b");  // bare words (may contain spaces) are strings
  cfg.apply_override("output.format=csv");
  cfg.apply_override("walls.0.kind=segment");
  cfg.apply_override("walls.1.kind=plane");  // index == size appends

  EXPECT_DOUBLE_EQ(cfg.get_double("material.kn", 0.0), 1e8);
  EXPECT_EQ(cfg.get_string("test.boundary", "", kBoundaries), "rigid");
  EXPECT_EQ(cfg.get_int("run.steps", 0), 1000);
  EXPECT_TRUE(cfg.get_bool("run.verbose", false));
  EXPECT_EQ(cfg.get_double_array("test.sizes", {}), (std::vector<double>{5, 10}));
  EXPECT_EQ(cfg.get_int_array("test.sizes", {}), (std::vector<std::int64_t>{5, 10}));
  EXPECT_EQ(cfg.get_string("output.dir", ""), "runs/a b");
  EXPECT_EQ(cfg.get_string("output.format", ""), "csv");
  ASSERT_EQ(cfg.array_size("walls"), 2u);
  EXPECT_EQ(cfg.get_string("walls.0.kind", ""), "segment");
  EXPECT_EQ(cfg.get_string("walls.1.kind", ""), "plane");
  EXPECT_NO_THROW(cfg.check_unknown_keys());
}

TEST(ConfigReader, BadOverridesAreRejected) {
  auto cfg = ConfigReader::from_string("[run]\nsteps = 10\n");
  EXPECT_EQ(error_of([&] { cfg.apply_override("run.steps"); }),
            "config error: --set 'run.steps' must be key=value");
  EXPECT_EQ(error_of([&] { cfg.apply_override(" =5"); }),
            "config error: --set ' =5' has an empty key");
  EXPECT_EQ(error_of([&] { cfg.apply_override("run..steps=5"); }),
            "config error: --set 'run..steps=5': key 'run..steps' has an empty part");
  EXPECT_EQ(error_of([&] { cfg.apply_override("run.steps.x=5"); }),
            "config error: --set 'run.steps.x=5': 'run.steps' is 10, not a table");
  EXPECT_TRUE(Contains(error_of([&] { cfg.apply_override("run.sizes=[1,2"); }),
              "config error: --set 'run.sizes=[1,2': cannot parse the value"));
}

TEST(ConfigReader, UnknownKeyFromAnOverrideSaysSo) {
  auto cfg = ConfigReader::from_string("[run]\nsteps = 10\n", "config.toml");
  cfg.apply_override("run.stpes=20");
  cfg.get_int("run.steps", 1);
  EXPECT_EQ(error_of([&] { cfg.check_unknown_keys(); }),
            "config error: unknown key 'run.stpes' set by --set (known keys in [run]: steps); "
            "did you mean 'run.steps'?");
}

TEST(ConfigReader, ResolvedTomlHoldsDefaultsSortedByTable) {
  auto cfg = ConfigReader::from_string("[run]\nsteps = 10\n", "config.toml");
  cfg.get_int("run.steps", 1);
  cfg.get_double("material.kn", 1e8);
  cfg.get_string("test.boundary", "rigid");
  cfg.get_bool("a_flag", true);
  EXPECT_EQ(cfg.resolved_toml(),
            "# Resolved configuration of config.toml: every value read, with defaults filled in.\n"
            "\n"
            "a_flag = true\n"
            "\n"
            "[material]\n"
            "kn = 100000000.0\n"
            "\n"
            "[run]\n"
            "steps = 10\n"
            "\n"
            "[test]\n"
            "boundary = \"rigid\"\n");
}

/// Reads the same keys, in the same way, from any reader.
struct Snapshot {
  double kn, friction, tiny, big, third;
  std::optional<double> damping, absent;
  std::int64_t steps, seed;
  bool verbose;
  std::string boundary, title;
  std::vector<double> sizes, empty;
  std::vector<std::int64_t> counts;
  std::size_t n_walls;
  std::vector<std::string> wall_kinds;
  std::vector<double> wall_offsets;
  std::vector<std::string> materials;
  bool operator==(const Snapshot&) const = default;
};

Snapshot read_all(ConfigReader& cfg) {
  Snapshot s;
  s.kn = cfg.get_double("material.kn", 1e7, Range::positive());
  s.friction = cfg.get_double("material.friction", 0.5, Range::closed(0, 1));
  s.tiny = cfg.get_double("material.tiny", 1e-300);
  s.big = cfg.get_double("material.big", 6.02214076e23);
  s.third = cfg.get_double("material.third", 1.0 / 3.0);
  s.damping = cfg.get_optional_double("material.damping");
  s.absent = cfg.get_optional_double("material.absent");
  s.steps = cfg.get_int("run.steps", 100, Range::at_least(1));
  s.seed = cfg.get_int("run.seed", -42);
  s.verbose = cfg.get_bool("run.verbose", false);
  s.boundary = cfg.get_string("test.boundary", "flexible", kBoundaries);
  s.title = cfg.get_string("run.title", "say \"hi\"\n\tthen 'go' \\ done");
  s.sizes = cfg.get_double_array("test.sizes", {0.1, 0.2});
  s.empty = cfg.get_double_array("test.empty", {});
  s.counts = cfg.get_int_array("test.counts", {1, 2, 3});
  s.n_walls = cfg.array_size("walls");
  for (std::size_t i = 0; i < s.n_walls; ++i) {
    s.wall_kinds.push_back(cfg.get_string("walls." + std::to_string(i) + ".kind", "plane"));
    s.wall_offsets.push_back(cfg.get_double("walls." + std::to_string(i) + ".offset", 0.0));
  }
  s.materials = cfg.child_tables("materials");
  for (const auto& m : s.materials) cfg.get_double("materials." + m + ".density", 2500.0);
  cfg.declare("study");
  return s;
}

TEST(ConfigReader, ResolvedTomlRoundTripsToTheSameValues) {
  auto cfg = ConfigReader::from_string(R"(
[material]
kn = 1e8
damping = 0.05
friction = 0.1
[run]
steps = 2000
verbose = true
[test]
sizes = [0.3, 1e-5, 7]
[[walls]]
kind = "segment"
[[walls]]
offset = 2.5
[[walls]]
[materials.steel]
[materials.glass]
density = 2200
[study]
name = "sweep"
values = [1, 2, 3]
[study.inner]
x = 1979-05-27T07:32:00Z
)", "config.toml");
  cfg.apply_override("run.seed=7");
  cfg.apply_override("test.boundary=rigid");
  const Snapshot first = read_all(cfg);
  ASSERT_NO_THROW(cfg.check_unknown_keys());
  EXPECT_EQ(first.n_walls, 3u);
  EXPECT_EQ(first.seed, 7);
  EXPECT_EQ(first.boundary, "rigid");
  EXPECT_EQ(first.materials, (std::vector<std::string>{"glass", "steel"}));

  const std::string text = cfg.resolved_toml();
  toml::table parsed;
  ASSERT_NO_THROW(parsed = toml::parse(text)) << text;
  EXPECT_EQ(parsed["study"]["name"].value<std::string>(), "sweep");

  auto again = ConfigReader::from_string(text, "resolved.toml");
  const Snapshot second = read_all(again);
  EXPECT_EQ(first, second) << text;
  EXPECT_NO_THROW(again.check_unknown_keys()) << text;
  EXPECT_EQ(again.resolved_toml().substr(again.resolved_toml().find('\n')),
            text.substr(text.find('\n')));
  EXPECT_TRUE(Contains(text, "friction = 0.1\n"));  // shortest form, not 0.10000000000000001
}

TEST(ConfigReader, ReadsAFile) {
  const auto path = std::filesystem::temp_directory_path() / "flexdem_config_reader_test.toml";
  {
    std::ofstream out(path);
    out << "[run]\nsteps = 3\n";
  }
  auto cfg = ConfigReader::from_file(path);
  EXPECT_EQ(cfg.get_int("run.steps", 0), 3);
  EXPECT_EQ(cfg.source_name(), path.string());
  std::filesystem::remove(path);
}

TEST(ConfigReader, MissingFileMessageNamesThePath) {
  const std::string msg = error_of([] { ConfigReader::from_file("no/such/dir/config.toml"); });
  EXPECT_EQ(msg, "config error: cannot read config 'no/such/dir/config.toml': no such file");
}

TEST(ConfigReader, ParseErrorNamesTheSourceLineAndColumn) {
  const std::string msg =
      error_of([] { ConfigReader::from_string("[run]\nsteps = = 3\n", "config.toml"); });
  EXPECT_TRUE(Contains(msg, "config error: cannot parse config.toml:2:"));
  EXPECT_FALSE(Contains(msg, "config.toml:1:"));
}

}  // namespace
}  // namespace flexdem

namespace flexdem {
namespace {

TEST(ConfigReader, NonAsciiOutsideStringsIsRefusedWithItsPositionAndAllowedInStringsAndComments) {
  try {
    (void)ConfigReader::from_string("# Mod\u00e8le\n[run]\ndim\u00e9 = 2\n", "c.toml");
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("c.toml:3:4: a non-ASCII character outside a string"), std::string::npos)
        << e.what();
  }
  auto ok = ConfigReader::from_string("# Mod\u00e8le \"\n[specimen]\nfile = \"sp\u00e9c \\\" \u00e9.csv\"\nx = '\u00e9'\n"
                                      "y = \"\"\"\n\u00e9\"\"\"\n");
  EXPECT_EQ(ok.get_string("specimen.file", ""), "sp\u00e9c \" \u00e9.csv");
  auto cfg = ConfigReader::from_string("");
  cfg.apply_override("specimen.file=sp\u00e9c.csv");  // not TOML: a bare word
  EXPECT_EQ(cfg.get_string("specimen.file", ""), "sp\u00e9c.csv");
}

}  // namespace
}  // namespace flexdem

namespace flexdem {
namespace {

TEST(ConfigReader, InputsTheFuzzerFoundAreRefusedCleanly) {
  auto empty_key = ConfigReader::from_string("\"\" = 13\n");
  EXPECT_THROW(empty_key.check_unknown_keys(), InputError);
  auto cfg = ConfigReader::from_string("");
  EXPECT_THROW(cfg.apply_override("study.a{3=1"), InputError);               // not a bare key
  EXPECT_THROW(cfg.apply_override(std::string("run.x=\xff\xfe")), InputError);  // not UTF-8
  // toml++ 3.3 scans a malformed number up to a value terminator, through quotes that a lexer
  // would take for a string, and tests the '\u00fa' it meets for white space (UB).
  const std::string through_quotes = error_of([] {
    (void)ConfigReader::from_string("ks = 1.0e\"\"__|='''8__EE\u00faEEE\n", "c.toml");
  });
  EXPECT_TRUE(Contains(through_quotes, "config error: cannot parse c.toml:1:")) << through_quotes;
  // The white space after a line-ending backslash is skipped with the same test.
  const std::string after_backslash =
      error_of([] { (void)ConfigReader::from_string("x = \"\"\"a \\\n   \u00e9\"\"\"\n", "c.toml"); });
  EXPECT_TRUE(Contains(after_backslash, "c.toml:2:4: a non-ASCII character right after a line-ending backslash"))
      << after_backslash;
  auto fine = ConfigReader::from_string("x = \"\"\"a \\\n   b\u00e9\"\"\"\ny = \"\"\"\"\u00e9\"\"\"\"\n");
  EXPECT_EQ(fine.get_string("x", ""), "a b\u00e9");
  EXPECT_EQ(fine.get_string("y", ""), "\"\u00e9\"");
  const std::string not_utf8 = error_of([] { (void)ConfigReader::from_string("# a\nx = \"\xc3(\"\n", "c.toml"); });
  EXPECT_TRUE(Contains(not_utf8, "c.toml:2:6: the text is not valid UTF-8")) << not_utf8;
}

}  // namespace
}  // namespace flexdem
