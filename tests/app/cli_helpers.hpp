#pragma once
// Running the flexdem binary from a test: a fresh folder per test, the command's output in a file.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "lab/study.hpp"

namespace flexdem::test {

namespace fs = std::filesystem;

/// A folder named after the running test, removed afterwards.
class Scratch {
 public:
  Scratch() {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    path_ = fs::temp_directory_path() / ("flexdem_app_" + std::string(info->test_suite_name()) + "_" + info->name() +
                                         "_" + std::to_string(::getpid()));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~Scratch() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  Scratch(const Scratch&) = delete;
  Scratch& operator=(const Scratch&) = delete;
  fs::path operator/(const std::string& name) const { return path_ / name; }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

inline std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

/// `flexdem ARGS...`, stdout and stderr into `output`; the exit code.
inline int flexdem(const std::vector<std::string>& args, const fs::path& output) {
  std::vector<std::string> argv{FLEXDEM_BINARY};
  argv.insert(argv.end(), args.begin(), args.end());
  return wait_process(start_process(argv, output));
}

inline std::string preset(const std::string& name) {
  return (fs::path(FLEXDEM_SOURCE_DIR) / "configs" / name).string();
}

/// A 300-disk biaxial run to 1% strain (about half a second) in `dir`.
inline void small_run(const fs::path& dir, const std::vector<std::string>& extra = {}) {
  std::vector<std::string> args{"run", preset("biaxial-small.toml"), "-o", dir.string(), "-q", "--no-plot",
                                "--set", "specimen.count=300", "--set", "test.target_strain=0.01",
                                "--set", "run.snapshot_every=0.005"};
  args.insert(args.end(), extra.begin(), extra.end());
  ASSERT_EQ(flexdem(args, dir.parent_path() / (dir.filename().string() + ".out")), 0)
      << slurp(dir.parent_path() / (dir.filename().string() + ".out"));
}

/// /usr/bin/python3 (or $FLEXDEM_PYTHON) can import `module`.
inline bool python_has(const std::string& module) {
  return wait_process(start_process({python_interpreter(), "-c", "import " + module}, "/dev/null")) == 0;
}

}  // namespace flexdem::test
