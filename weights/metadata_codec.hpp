// Byte encoding of metadata entries (docs/weights-format.md section 4), shared
// by the writer and the reader.
#pragma once

#include <cstdint>
#include <optional>
#include <string>

#include "engine/status.hpp"
#include "weights/metadata.hpp"

namespace grasprt::weights {

// Appends one entry (key_len, key, type, value_bytes, value) to `out`.
void encode_metadata_entry(std::string* out, const std::string& key, const MetaValue& value);

// Decodes `size` value bytes of raw type `type` for key `key`. Returns nullopt
// when the type is unknown and `skip_unknown` (file of a newer minor version);
// otherwise every rule violation is an error naming the key.
Result<std::optional<MetaValue>> decode_metadata_value(uint8_t type, const std::byte* data,
                                                       uint64_t size, uint64_t file_offset,
                                                       bool skip_unknown, const std::string& key);

}  // namespace grasprt::weights
