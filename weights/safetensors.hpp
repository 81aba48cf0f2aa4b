// Strict parser of a safetensors file's header (8-byte little-endian header
// length, JSON header, byte buffer), for the converter. It enforces what the
// reference implementation enforces (huggingface/safetensors tensor.rs):
// header length <= 100 MB, a JSON object, no duplicate keys, known dtypes,
// shapes of non-negative integers, byte sizes that match dtype x shape and
// offsets that tile the buffer exactly with nothing after it.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "engine/shape.hpp"
#include "engine/status.hpp"
#include "weights/format.hpp"

namespace grasprt::weights {

inline constexpr uint64_t kSafetensorsMaxHeader = 100'000'000;

struct SafetensorsTensor {
  std::string name;
  FileDType dtype = FileDType::kInvalid;
  Shape shape;
  uint64_t offset = 0;  // absolute offset in the file
  uint64_t byte_length = 0;
};

struct SafetensorsHeader {
  std::vector<SafetensorsTensor> tensors;                     // in buffer order
  std::vector<std::pair<std::string, std::string>> metadata;  // "__metadata__"
};

// `source` names the file in errors. kCorruptFile for a broken rule,
// kOutOfRange for a header above the limit, kUnsupported for a dtype .grw
// has no equivalent for (F8_*, F4, F6_*, C64) or a rank above 8.
Result<SafetensorsHeader> parse_safetensors(const std::byte* data, uint64_t size,
                                            const std::string& source);

// The safetensors dtype string ("F32", "BF16", ...) of a .grw dtype.
const char* safetensors_dtype_name(FileDType t);

}  // namespace grasprt::weights
