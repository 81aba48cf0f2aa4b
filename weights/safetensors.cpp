#include "weights/safetensors.hpp"

#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>
#include <set>

namespace grasprt::weights {
namespace {

using nlohmann::json;

struct DTypeName {
  const char* name;
  FileDType dtype;
};
constexpr DTypeName kDTypes[] = {
    {"BOOL", FileDType::kBool}, {"U8", FileDType::kU8},   {"I8", FileDType::kI8},
    {"I16", FileDType::kI16},   {"U16", FileDType::kU16}, {"F16", FileDType::kF16},
    {"BF16", FileDType::kBF16}, {"I32", FileDType::kI32}, {"U32", FileDType::kU32},
    {"F32", FileDType::kF32},   {"F64", FileDType::kF64}, {"I64", FileDType::kI64},
    {"U64", FileDType::kU64},
};
// Valid safetensors dtypes without a .grw equivalent yet.
constexpr const char* kUnsupportedDTypes[] = {"F4",          "F6_E2M3",     "F6_E3M2",
                                              "F8_E5M2",     "F8_E4M3",     "F8_E8M0",
                                              "F8_E4M3FNUZ", "F8_E5M2FNUZ", "C64"};

Status corrupt(const std::string& source, const std::string& msg) {
  return make_error(ErrorCode::kCorruptFile, "'" + source + "': " + msg);
}

// Parses with a callback that records the first duplicate key of any object
// (nlohmann keeps the last one silently; safetensors forbids duplicates).
Result<json> parse_json(std::string_view text, const std::string& source) {
  std::vector<std::set<std::string>> open_objects;
  std::string duplicate;
  auto cb = [&](int, json::parse_event_t ev, json& parsed) {
    switch (ev) {
      case json::parse_event_t::object_start:
        open_objects.emplace_back();
        break;
      case json::parse_event_t::object_end:
        if (!open_objects.empty()) open_objects.pop_back();
        break;
      case json::parse_event_t::key:
        if (!open_objects.empty() &&
            !open_objects.back().insert(parsed.get<std::string>()).second && duplicate.empty()) {
          duplicate = parsed.get<std::string>();
        }
        break;
      default:
        break;
    }
    return true;
  };
  json j = json::parse(text.begin(), text.end(), cb, /*allow_exceptions=*/false);
  if (j.is_discarded()) return corrupt(source, "header is not valid JSON");
  if (!duplicate.empty()) return corrupt(source, "duplicate key '" + duplicate + "' in the header");
  return j;
}

Result<uint64_t> get_uint(const json& v, const std::string& source, const std::string& what) {
  if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<int64_t>() >= 0)) {
    return corrupt(source, what + " must be a non-negative integer, got " + v.dump());
  }
  return v.get<uint64_t>();
}

Result<SafetensorsTensor> parse_entry(const std::string& name, const json& e,
                                      const std::string& source) {
  const std::string tn = "tensor '" + name + "'";
  if (!e.is_object()) return corrupt(source, tn + " is not a JSON object");
  for (const auto& [k, v] : e.items()) {
    (void)v;
    if (k != "dtype" && k != "shape" && k != "data_offsets") {
      return corrupt(source, tn + " has unknown field '" + k + "'");
    }
  }
  if (!e.contains("dtype") || !e.contains("shape") || !e.contains("data_offsets")) {
    return corrupt(source, tn + " needs dtype, shape and data_offsets");
  }
  const json& dt = e["dtype"];
  if (!dt.is_string()) return corrupt(source, tn + " dtype is not a string");
  SafetensorsTensor t;
  t.name = name;
  const std::string dts = dt.get<std::string>();
  for (const auto& d : kDTypes)
    if (dts == d.name) t.dtype = d.dtype;
  if (t.dtype == FileDType::kInvalid) {
    for (const char* u : kUnsupportedDTypes) {
      if (dts == u) {
        return make_error(ErrorCode::kUnsupported, "'" + source + "': " + tn + " has dtype " + dts +
                                                       ", not supported by .grw");
      }
    }
    return corrupt(source, tn + " has unknown dtype '" + dts + "'");
  }
  const json& sh = e["shape"];
  if (!sh.is_array()) return corrupt(source, tn + " shape is not an array");
  if (sh.size() > static_cast<size_t>(kMaxRank)) {
    return make_error(ErrorCode::kUnsupported, "'" + source + "': " + tn + " has rank " +
                                                   std::to_string(sh.size()) + " (at most 8)");
  }
  int64_t dims[kMaxRank] = {};
  for (size_t k = 0; k < sh.size(); ++k) {
    GRASPRT_ASSIGN_OR_RETURN(uint64_t d, get_uint(sh[k], source, tn + " shape entry"));
    if (d > kMaxDim) return corrupt(source, tn + " dim " + std::to_string(d) + " is too large");
    dims[k] = static_cast<int64_t>(d);
  }
  GRASPRT_ASSIGN_OR_RETURN(t.shape, Shape::from(dims, static_cast<int>(sh.size())));
  const json& off = e["data_offsets"];
  if (!off.is_array() || off.size() != 2)
    return corrupt(source, tn + " data_offsets must be [begin, end]");
  GRASPRT_ASSIGN_OR_RETURN(uint64_t begin, get_uint(off[0], source, tn + " data_offsets"));
  GRASPRT_ASSIGN_OR_RETURN(uint64_t end, get_uint(off[1], source, tn + " data_offsets"));
  if (end < begin)
    return corrupt(source, tn + " data_offsets end " + std::to_string(end) + " < begin");
  Result<int64_t> numel = t.shape.checked_numel();
  uint64_t nbytes = 0;
  if (!numel ||
      __builtin_mul_overflow(static_cast<uint64_t>(*numel), file_dtype_size(t.dtype), &nbytes)) {
    return corrupt(source, tn + " byte size of " + t.shape.to_string() + " overflows");
  }
  if (nbytes != end - begin) {
    return corrupt(source, tn + " spans " + std::to_string(end - begin) + " bytes but " + dts +
                               t.shape.to_string() + " needs " + std::to_string(nbytes));
  }
  t.offset = begin;  // relative for now
  t.byte_length = nbytes;
  return t;
}

}  // namespace

const char* safetensors_dtype_name(FileDType t) {
  for (const auto& d : kDTypes)
    if (d.dtype == t) return d.name;
  return "?";
}

Result<SafetensorsHeader> parse_safetensors(const std::byte* data, uint64_t size,
                                            const std::string& source) {
  if (size < 8)
    return corrupt(source, "file of " + std::to_string(size) + " bytes has no header length");
  uint64_t n = 0;
  std::memcpy(&n, data, 8);
  if (n > kSafetensorsMaxHeader) {
    return make_error(ErrorCode::kOutOfRange, "'" + source + "': header length " +
                                                  std::to_string(n) +
                                                  " exceeds the safetensors limit 100000000");
  }
  if (n > size - 8) {
    return corrupt(source, "header length " + std::to_string(n) + " exceeds the " +
                               std::to_string(size - 8) + " bytes after it");
  }
  const std::string_view text(reinterpret_cast<const char*>(data) + 8, static_cast<size_t>(n));
  const size_t first = text.find_first_not_of(" \t\r\n");
  if (first == std::string_view::npos || text[first] != '{') {
    return corrupt(source, "header does not start with '{'");
  }
  GRASPRT_ASSIGN_OR_RETURN(json j, parse_json(text, source));
  if (!j.is_object()) return corrupt(source, "header is not a JSON object");

  SafetensorsHeader h;
  for (const auto& [name, e] : j.items()) {
    if (name == "__metadata__") {
      if (!e.is_object()) return corrupt(source, "__metadata__ is not an object");
      for (const auto& [k, v] : e.items()) {
        if (!v.is_string())
          return corrupt(source, "__metadata__ value of '" + k + "' is not a string");
        h.metadata.emplace_back(k, v.get<std::string>());
      }
      continue;
    }
    if (name.empty()) return corrupt(source, "empty tensor name");
    GRASPRT_ASSIGN_OR_RETURN(SafetensorsTensor t, parse_entry(name, e, source));
    h.tensors.push_back(std::move(t));
  }
  std::stable_sort(h.tensors.begin(), h.tensors.end(), [](const auto& a, const auto& b) {
    return a.offset != b.offset ? a.offset < b.offset : a.byte_length < b.byte_length;
  });
  // The tensors must tile the buffer: no holes (no polyglots), no overlaps.
  const uint64_t buffer = size - 8 - n;
  uint64_t expected = 0;
  for (auto& t : h.tensors) {
    if (t.offset != expected) {
      return corrupt(source, "tensor '" + t.name + "' starts at buffer byte " +
                                 std::to_string(t.offset) + ", expected " +
                                 std::to_string(expected) +
                                 (t.offset < expected ? " (overlap)" : " (hole)"));
    }
    expected += t.byte_length;  // <= buffer checked below before it can wrap
    if (expected > buffer) {
      return corrupt(source, "tensor '" + t.name + "' ends at buffer byte " +
                                 std::to_string(expected) + ", past the end of the " +
                                 std::to_string(buffer) + "-byte buffer");
    }
    t.offset += 8 + n;
  }
  if (expected != buffer) {
    return corrupt(
        source, std::to_string(buffer - expected) + " bytes of the buffer after the last tensor");
  }
  return h;
}

}  // namespace grasprt::weights
