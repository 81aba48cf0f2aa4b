// Embeds a JSON model config (e.g. diffusers' config.json) as typed metadata:
// objects become dotted keys under `prefix`, integers i64 (u64 above
// INT64_MAX), floats f64, booleans bool, strings string, homogeneous arrays
// typed arrays (integers mixed with floats become f64), anything else
// (null, nested arrays, arrays of objects, mixed arrays) its JSON text.
#pragma once

#include <string>
#include <string_view>

#include "engine/status.hpp"
#include "weights/metadata.hpp"

namespace grasprt::weights {

// kCorruptFile for text that is not a JSON object; kInvalidArgument for a key
// that cannot be a metadata key (over 255 bytes, not printable ASCII).
Status embed_json_config(std::string_view json_text, const std::string& prefix, Metadata* out,
                         const std::string& source);

}  // namespace grasprt::weights
