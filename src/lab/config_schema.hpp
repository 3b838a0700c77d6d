#pragma once
// The config file of a compression test: every key, its default and its range.
#include "io/config_reader.hpp"
#include "lab/compression_test.hpp"

namespace flexdem {

/// Reads (and validates) every key of a biaxial/triaxial config. Unknown keys
/// are reported by cfg.check_unknown_keys() afterwards.
CompressionSpec read_compression_spec(ConfigReader& cfg);

/// The lowest porosity radius expansion can reach (random close packing) for radii uniform in
/// [rmin, ratio rmin]: specimen.porosity below it is refused.
double min_porosity(int dimension, double radius_ratio);

}  // namespace flexdem
