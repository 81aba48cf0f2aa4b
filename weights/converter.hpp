// safetensors -> .grw conversion behind `grasprt convert` (docs/weights-format.md
// section 10): several inputs merge into one file with per-input name
// prefixes, optional renaming tables, configs embedded as typed metadata and
// optional floating-point dtype conversion.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "engine/status.hpp"
#include "weights/format.hpp"

namespace grasprt::weights {

struct ConvertSource {
  std::string prefix;  // "" or e.g. "unet": names become "unet.<name>"
  std::string path;
};

struct ConvertOptions {
  std::vector<ConvertSource> inputs;   // safetensors files
  std::vector<ConvertSource> configs;  // JSON configs -> "[prefix.]config.*"
  std::vector<std::string> maps;       // name map specs applied in order to source names
  std::optional<FileDType> dtype;      // f32, f16 or bf16: converts floating tensors
  std::string output;
};

struct ConvertSummary {
  size_t tensors = 0;
  size_t renamed = 0;
  size_t converted = 0;  // tensors whose dtype changed
  uint64_t tensor_bytes = 0;
  size_t metadata = 0;
};

// Writes options.output atomically. Errors name the input file and tensor.
Result<ConvertSummary> convert_safetensors(const ConvertOptions& options);

}  // namespace grasprt::weights
