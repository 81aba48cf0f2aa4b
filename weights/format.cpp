#include "weights/format.hpp"

#include <string>

namespace grasprt::weights {

size_t meta_scalar_size(MetaType t) {
  switch (t) {
    case MetaType::kU8:
    case MetaType::kI8:
    case MetaType::kBool:
      return 1;
    case MetaType::kU16:
    case MetaType::kI16:
      return 2;
    case MetaType::kU32:
    case MetaType::kI32:
    case MetaType::kF32:
      return 4;
    case MetaType::kU64:
    case MetaType::kI64:
    case MetaType::kF64:
      return 8;
    case MetaType::kInvalid:
    case MetaType::kString:
    case MetaType::kArray:
      return 0;
  }
  return 0;
}

std::string_view meta_type_name(MetaType t) {
  switch (t) {
    case MetaType::kInvalid:
      return "invalid";
    case MetaType::kU8:
      return "u8";
    case MetaType::kI8:
      return "i8";
    case MetaType::kU16:
      return "u16";
    case MetaType::kI16:
      return "i16";
    case MetaType::kU32:
      return "u32";
    case MetaType::kI32:
      return "i32";
    case MetaType::kU64:
      return "u64";
    case MetaType::kI64:
      return "i64";
    case MetaType::kF32:
      return "f32";
    case MetaType::kF64:
      return "f64";
    case MetaType::kBool:
      return "bool";
    case MetaType::kString:
      return "string";
    case MetaType::kArray:
      return "array";
  }
  return "unknown";
}

size_t file_dtype_size(FileDType t) {
  switch (t) {
    case FileDType::kF64:
    case FileDType::kI64:
    case FileDType::kU64:
      return 8;
    case FileDType::kF32:
    case FileDType::kI32:
    case FileDType::kU32:
      return 4;
    case FileDType::kF16:
    case FileDType::kBF16:
    case FileDType::kI16:
    case FileDType::kU16:
      return 2;
    case FileDType::kI8:
    case FileDType::kU8:
    case FileDType::kBool:
      return 1;
    case FileDType::kInvalid:
      return 0;
  }
  return 0;
}

namespace {
constexpr std::string_view kDTypeNames[] = {"invalid", "f32", "f16", "bf16", "f64", "i8",  "i16",
                                            "i32",     "i64", "u8",  "u16",  "u32", "u64", "bool"};
}  // namespace

std::string file_dtype_name(FileDType t) {
  const auto v = static_cast<uint16_t>(t);
  if (v >= 1 && v <= kMaxKnownDType) return std::string(kDTypeNames[v]);
  return "dtype#" + std::to_string(v);
}

std::optional<FileDType> file_dtype_from_name(std::string_view name) {
  for (uint16_t v = 1; v <= kMaxKnownDType; ++v)
    if (kDTypeNames[v] == name) return static_cast<FileDType>(v);
  return std::nullopt;
}

std::optional<DType> to_engine_dtype(FileDType t) {
  switch (t) {
    case FileDType::kF32:
      return DType::kF32;
    case FileDType::kF16:
      return DType::kF16;
    case FileDType::kBF16:
      return DType::kBF16;
    case FileDType::kF64:
      return DType::kF64;
    case FileDType::kI8:
      return DType::kI8;
    case FileDType::kI32:
      return DType::kI32;
    case FileDType::kI64:
      return DType::kI64;
    case FileDType::kU8:
      return DType::kU8;
    case FileDType::kBool:
      return DType::kBool;
    default:
      return std::nullopt;
  }
}

FileDType from_engine_dtype(DType t) {
  switch (t) {
    case DType::kF32:
      return FileDType::kF32;
    case DType::kF64:
      return FileDType::kF64;
    case DType::kBF16:
      return FileDType::kBF16;
    case DType::kF16:
      return FileDType::kF16;
    case DType::kI32:
      return FileDType::kI32;
    case DType::kI64:
      return FileDType::kI64;
    case DType::kI8:
      return FileDType::kI8;
    case DType::kU8:
      return FileDType::kU8;
    case DType::kBool:
      return FileDType::kBool;
  }
  return FileDType::kInvalid;
}

}  // namespace grasprt::weights
