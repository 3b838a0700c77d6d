#include "io/atomic_file.hpp"

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <system_error>

#include "core/types.hpp"

namespace flexdem {

namespace fs = std::filesystem;

void write_file_atomic(const fs::path& path, std::string_view content) {
  const auto fail = [&](const std::string& why) {
    return std::runtime_error(fmt::format("cannot write file '{}': {}", path.string(), why));
  };
  std::error_code ec;
  if (path.has_parent_path()) {
    fs::create_directories(path.parent_path(), ec);
    if (ec) throw fail(fmt::format("cannot create folder '{}': {}", path.parent_path().string(), ec.message()));
  }
  // Same folder as the target: rename is atomic only within one file system.
  fs::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw fail(fmt::format("cannot open '{}': {}", tmp.string(), std::strerror(errno)));
    out.write(content.data(), static_cast<std::streamsize>(content.size()));
    out.flush();
    out.close();
    if (out.fail()) {
      const std::string why = std::strerror(errno);
      fs::remove(tmp, ec);
      throw fail(fmt::format("write to '{}' failed: {}", tmp.string(), why));
    }
  }
  fs::rename(tmp, path, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(tmp, ec);
    throw fail(fmt::format("cannot rename '{}' over it: {}", tmp.string(), why));
  }
}

std::string read_file(const fs::path& path) {
  const auto fail = [&](const std::string& why) {
    return InputError(fmt::format("cannot read file '{}': {}", path.string(), why));
  };
  std::error_code ec;
  const auto st = fs::status(path, ec);
  if (!fs::exists(st)) throw fail("no such file");
  if (fs::is_directory(st)) throw fail("it is a folder");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw fail(std::strerror(errno));
  std::string content{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
  if (in.bad()) throw fail("read error");
  return content;
}

}  // namespace flexdem
