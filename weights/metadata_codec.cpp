#include "weights/metadata_codec.hpp"

#include <cstring>

#include "weights/byte_cursor.hpp"
#include "weights/byte_sink.hpp"
#include "weights/utf8.hpp"

namespace grasprt::weights {
namespace {

void put_scalar(std::string* out, const auto& x) {
  using T = std::decay_t<decltype(x)>;
  if constexpr (std::is_same_v<T, bool>) {
    put_bytes<uint8_t>(out, x ? 1 : 0);
  } else {
    put_bytes<T>(out, x);
  }
}

// Value bytes without the entry prefix.
std::string encode_value(const MetaValue& value) {
  std::string v;
  std::visit(
      [&](const auto& x) {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, std::string>) {
          v = x;
        } else if constexpr (std::is_arithmetic_v<T>) {
          put_scalar(&v, x);
        } else {
          put_bytes<uint8_t>(&v, static_cast<uint8_t>(value.element_type()));
          put_bytes<uint64_t>(&v, x.size());
          for (const auto& e : x) {
            if constexpr (std::is_same_v<std::decay_t<decltype(e)>, std::string>) {
              put_bytes<uint32_t>(&v, static_cast<uint32_t>(e.size()));
              v += e;
            } else {
              put_scalar(&v, static_cast<typename T::value_type>(e));
            }
          }
        }
      },
      value.storage());
  return v;
}

Status corrupt(const std::string& key, uint64_t offset, const std::string& what) {
  return make_error(ErrorCode::kCorruptFile, "metadata '" + key + "' (value at byte " +
                                                 std::to_string(offset) + "): " + what);
}

template <typename T>
T load(const std::byte* p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  return v;
}

Result<MetaValue> decode_scalar(MetaType t, const std::byte* p, uint64_t offset,
                                const std::string& key) {
  switch (t) {
    case MetaType::kU8:
      return MetaValue(load<uint8_t>(p));
    case MetaType::kI8:
      return MetaValue(load<int8_t>(p));
    case MetaType::kU16:
      return MetaValue(load<uint16_t>(p));
    case MetaType::kI16:
      return MetaValue(load<int16_t>(p));
    case MetaType::kU32:
      return MetaValue(load<uint32_t>(p));
    case MetaType::kI32:
      return MetaValue(load<int32_t>(p));
    case MetaType::kU64:
      return MetaValue(load<uint64_t>(p));
    case MetaType::kI64:
      return MetaValue(load<int64_t>(p));
    case MetaType::kF32:
      return MetaValue(load<float>(p));
    case MetaType::kF64:
      return MetaValue(load<double>(p));
    case MetaType::kBool: {
      const auto b = load<uint8_t>(p);
      if (b > 1) return corrupt(key, offset, "bool value " + std::to_string(b) + " is not 0 or 1");
      return MetaValue(b == 1);
    }
    default:
      return make_error(ErrorCode::kInternal, "decode_scalar on a non-scalar type");
  }
}

Result<std::string> decode_string(const std::byte* p, uint64_t n, uint64_t offset,
                                  const std::string& key) {
  if (n > kMaxStringBytes) {
    return make_error(ErrorCode::kOutOfRange, "metadata '" + key + "': string of " +
                                                  std::to_string(n) + " bytes exceeds the limit " +
                                                  std::to_string(kMaxStringBytes));
  }
  std::string s(reinterpret_cast<const char*>(p), static_cast<size_t>(n));
  if (!is_valid_utf8(s)) return corrupt(key, offset, "string is not valid UTF-8");
  return s;
}

template <typename T>
Result<MetaValue> decode_scalar_array(MetaType elem, const std::byte* p, uint64_t count,
                                      uint64_t offset, const std::string& key) {
  std::vector<T> v;
  v.reserve(static_cast<size_t>(count));  // count * size == bytes present, checked by the caller
  const size_t esize = meta_scalar_size(elem);
  for (uint64_t i = 0; i < count; ++i) {
    GRASPRT_ASSIGN_OR_RETURN(MetaValue x,
                             decode_scalar(elem, p + i * esize, offset + i * esize, key));
    v.push_back(*x.get_if<T>());
  }
  return MetaValue(std::move(v));
}

Result<MetaValue> decode_array(const std::byte* data, uint64_t size, uint64_t offset,
                               bool skip_unknown, bool* skipped, const std::string& key) {
  ByteCursor cur(data, size, offset);
  uint8_t elem_raw = 0;
  uint64_t count = 0;
  GRASPRT_RETURN_IF_ERROR(cur.read(&elem_raw, "array element type of '" + key + "'"));
  GRASPRT_RETURN_IF_ERROR(cur.read(&count, "array count of '" + key + "'"));
  if (elem_raw == static_cast<uint8_t>(MetaType::kArray)) {
    return corrupt(key, offset, "nested arrays are not allowed");
  }
  if (elem_raw == 0 || elem_raw > kMaxKnownMetaType) {
    if (skip_unknown) {
      *skipped = true;
      return MetaValue();
    }
    return corrupt(key, offset, "unknown array element type " + std::to_string(elem_raw));
  }
  if (count > kMaxArrayCount) {
    return make_error(ErrorCode::kOutOfRange, "metadata '" + key + "': array count " +
                                                  std::to_string(count) + " exceeds the limit " +
                                                  std::to_string(kMaxArrayCount));
  }
  const auto elem = static_cast<MetaType>(elem_raw);
  const uint64_t left = cur.remaining();
  if (elem == MetaType::kString) {
    // Each element needs at least its 4-byte length: bound the count by the
    // bytes present before reserving anything.
    if (count > left / 4) {
      return corrupt(key, offset,
                     "array of " + std::to_string(count) + " strings cannot fit in " +
                         std::to_string(left) + " bytes");
    }
    std::vector<std::string> v;
    v.reserve(static_cast<size_t>(count));
    for (uint64_t i = 0; i < count; ++i) {
      uint32_t len = 0;
      const std::string what = "string " + std::to_string(i) + " of '" + key + "'";
      GRASPRT_RETURN_IF_ERROR(cur.read(&len, what));
      const uint64_t at = cur.position();
      const std::byte* p = nullptr;
      GRASPRT_RETURN_IF_ERROR(cur.take(len, &p, what));
      GRASPRT_ASSIGN_OR_RETURN(std::string s, decode_string(p, len, at, key));
      v.push_back(std::move(s));
    }
    if (cur.remaining() != 0) {
      return corrupt(key, offset, std::to_string(cur.remaining()) + " bytes after the last string");
    }
    return MetaValue(std::move(v));
  }
  const uint64_t esize = meta_scalar_size(elem);
  if (count > left / esize || count * esize != left) {
    return corrupt(key, offset,
                   "value_bytes " + std::to_string(size) + " != 9 + " + std::to_string(count) +
                       " x " + std::to_string(esize));
  }
  const std::byte* p = data + 9;
  const uint64_t at = offset + 9;
  switch (elem) {
    case MetaType::kU8:
      return decode_scalar_array<uint8_t>(elem, p, count, at, key);
    case MetaType::kI8:
      return decode_scalar_array<int8_t>(elem, p, count, at, key);
    case MetaType::kU16:
      return decode_scalar_array<uint16_t>(elem, p, count, at, key);
    case MetaType::kI16:
      return decode_scalar_array<int16_t>(elem, p, count, at, key);
    case MetaType::kU32:
      return decode_scalar_array<uint32_t>(elem, p, count, at, key);
    case MetaType::kI32:
      return decode_scalar_array<int32_t>(elem, p, count, at, key);
    case MetaType::kU64:
      return decode_scalar_array<uint64_t>(elem, p, count, at, key);
    case MetaType::kI64:
      return decode_scalar_array<int64_t>(elem, p, count, at, key);
    case MetaType::kF32:
      return decode_scalar_array<float>(elem, p, count, at, key);
    case MetaType::kF64:
      return decode_scalar_array<double>(elem, p, count, at, key);
    case MetaType::kBool:
      return decode_scalar_array<bool>(elem, p, count, at, key);
    default:
      return make_error(ErrorCode::kInternal, "unhandled array element type");
  }
}

}  // namespace

void encode_metadata_entry(std::string* out, const std::string& key, const MetaValue& value) {
  const std::string v = encode_value(value);
  put_bytes<uint16_t>(out, static_cast<uint16_t>(key.size()));
  *out += key;
  put_bytes<uint8_t>(out, static_cast<uint8_t>(value.type()));
  put_bytes<uint64_t>(out, v.size());
  *out += v;
}

Result<std::optional<MetaValue>> decode_metadata_value(uint8_t type, const std::byte* data,
                                                       uint64_t size, uint64_t file_offset,
                                                       bool skip_unknown, const std::string& key) {
  if (type == 0 || type > kMaxKnownMetaType) {
    if (skip_unknown) return std::optional<MetaValue>();
    return corrupt(key, file_offset, "unknown value type " + std::to_string(type));
  }
  const auto t = static_cast<MetaType>(type);
  if (t == MetaType::kString) {
    GRASPRT_ASSIGN_OR_RETURN(std::string s, decode_string(data, size, file_offset, key));
    return std::optional<MetaValue>(MetaValue(std::move(s)));
  }
  if (t == MetaType::kArray) {
    bool skipped = false;
    GRASPRT_ASSIGN_OR_RETURN(MetaValue v,
                             decode_array(data, size, file_offset, skip_unknown, &skipped, key));
    if (skipped) return std::optional<MetaValue>();
    return std::optional<MetaValue>(std::move(v));
  }
  const size_t n = meta_scalar_size(t);
  if (size != n) {
    return corrupt(key, file_offset,
                   std::string(meta_type_name(t)) + " needs value_bytes " + std::to_string(n) +
                       ", found " + std::to_string(size));
  }
  GRASPRT_ASSIGN_OR_RETURN(MetaValue v, decode_scalar(t, data, file_offset, key));
  return std::optional<MetaValue>(std::move(v));
}

}  // namespace grasprt::weights
