#pragma once
// The config file of a compression test: every key, its default and its range.
#include "io/config_reader.hpp"
#include "lab/compression_test.hpp"

namespace flexdem {

/// Reads (and validates) every key of a biaxial/triaxial config. Unknown keys
/// are reported by cfg.check_unknown_keys() afterwards.
CompressionSpec read_compression_spec(ConfigReader& cfg);

}  // namespace flexdem
