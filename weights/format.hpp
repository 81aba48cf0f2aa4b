// Constants and stable enums of the .grw format (docs/weights-format.md).
// The numbers here are on disk: never change or reuse one.
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string_view>

#include "engine/dtype.hpp"

namespace grasprt::weights {

inline constexpr unsigned char kMagic[8] = {0x89, 'G', 'R', 'W', '\r', '\n', 0x1a, '\n'};
inline constexpr uint16_t kMajorVersion = 1;
inline constexpr uint16_t kMinorVersion = 0;
inline constexpr uint8_t kLittleEndian = 1;

inline constexpr size_t kPreambleBytes = 64;
inline constexpr uint64_t kAlignment = 64;

// Preamble field offsets (section 3).
namespace preamble {
inline constexpr size_t kMagic = 0, kMajor = 8, kMinor = 10, kEndianness = 12, kReserved = 13,
                        kHeaderBytes = 16, kFileBytes = 24, kMetadataCount = 32, kTensorCount = 36,
                        kMetadataOffset = 40, kTableOffset = 48, kFlags = 56, kHeaderCrc = 60;
}  // namespace preamble

// Bounds on everything a file declares (sections 3-5).
inline constexpr uint64_t kMaxHeaderBytes = uint64_t{256} << 20;
inline constexpr uint32_t kMaxMetadataCount = 65536;
inline constexpr uint32_t kMaxTensorCount = 1u << 20;
inline constexpr size_t kMaxKeyBytes = 255;
inline constexpr size_t kMaxNameBytes = 512;
inline constexpr uint64_t kMaxStringBytes = uint64_t{64} << 20;
inline constexpr uint64_t kMaxArrayCount = uint64_t{1} << 24;
inline constexpr uint64_t kMaxDim = uint64_t{1} << 62;
inline constexpr int kMaxRank = 8;

// Metadata value types (section 4).
enum class MetaType : uint8_t {
  kInvalid = 0,
  kU8 = 1,
  kI8 = 2,
  kU16 = 3,
  kI16 = 4,
  kU32 = 5,
  kI32 = 6,
  kU64 = 7,
  kI64 = 8,
  kF32 = 9,
  kF64 = 10,
  kBool = 11,
  kString = 12,
  kArray = 13,
};
inline constexpr uint8_t kMaxKnownMetaType = 13;
// Bytes of one scalar of `t`; 0 for string/array/invalid.
size_t meta_scalar_size(MetaType t);
std::string_view meta_type_name(MetaType t);

// Tensor dtypes (section 5).
enum class FileDType : uint16_t {
  kInvalid = 0,
  kF32 = 1,
  kF16 = 2,
  kBF16 = 3,
  kF64 = 4,
  kI8 = 5,
  kI16 = 6,
  kI32 = 7,
  kI64 = 8,
  kU8 = 9,
  kU16 = 10,
  kU32 = 11,
  kU64 = 12,
  kBool = 13,
};
inline constexpr uint16_t kMaxKnownDType = 13;
// Bytes per element; 0 for an unknown value.
size_t file_dtype_size(FileDType t);
// "f32", ..., or "dtype#N" for unknown values.
std::string file_dtype_name(FileDType t);
// Parses "f32", "bf16", ... (the names file_dtype_name prints).
std::optional<FileDType> file_dtype_from_name(std::string_view name);
// The in-memory dtype a tensor of this file dtype is viewed as; nullopt where
// the engine has none (i16, u16, u32, u64, unknown).
std::optional<DType> to_engine_dtype(FileDType t);
FileDType from_engine_dtype(DType t);

inline constexpr uint64_t align_up(uint64_t x) {
  return (x + (kAlignment - 1)) & ~(kAlignment - 1);
}

}  // namespace grasprt::weights
