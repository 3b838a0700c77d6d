// libFuzzer target over the config reader and the compression test schema.
//
// Input: an optional first line "--set KEY=VALUE" (an override), then a TOML document. The
// reader must either accept it or refuse it with an InputError; anything else (a crash, another
// exception, a sanitizer report) is a bug. Accepted configs must round-trip: the resolved TOML
// read again gives the same resolved TOML.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstdio>
#include <string>
#include <string_view>

#include "core/types.hpp"
#include "io/config_reader.hpp"
#include "lab/config_schema.hpp"

namespace {

std::string resolve(flexdem::ConfigReader& cfg) {
  (void)flexdem::read_compression_spec(cfg);
  cfg.check_unknown_keys();
  return cfg.resolved_toml();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::string_view text(reinterpret_cast<const char*>(data), size);
  std::string_view override_line;
  if (text.starts_with("--set ")) {
    const std::size_t eol = text.find('\n');
    override_line = text.substr(6, eol == std::string_view::npos ? std::string_view::npos : eol - 6);
    text = eol == std::string_view::npos ? std::string_view() : text.substr(eol + 1);
  }
  std::string resolved;
  try {
    auto cfg = flexdem::ConfigReader::from_string(text, "fuzz.toml");
    if (!override_line.empty()) cfg.apply_override(override_line);
    resolved = resolve(cfg);
  } catch (const flexdem::InputError&) {
    return 0;  // refused with a message: fine
  }
  try {
    auto again = flexdem::ConfigReader::from_string(resolved, "fuzz.toml");  // the same name: it heads the text
    if (resolve(again) != resolved) {
      std::fprintf(stderr, "resolved config does not round-trip:\n%s\n", resolved.c_str());
      std::abort();
    }
  } catch (const flexdem::InputError& e) {
    std::fprintf(stderr, "resolved config is refused: %s\n%s\n", e.what(), resolved.c_str());
    std::abort();
  }
  return 0;
}
