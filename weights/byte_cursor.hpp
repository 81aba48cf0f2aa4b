// Bounds-checked little-endian reads from an untrusted byte range. Every read
// checks the bytes left first; errors name what was being read and its
// absolute byte offset in the file.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>

#include "engine/status.hpp"

namespace grasprt::weights {

class ByteCursor {
 public:
  // [data, data + size) is readable; `file_offset` is data's absolute offset
  // in the file (for messages and position()).
  ByteCursor(const std::byte* data, uint64_t size, uint64_t file_offset)
      : data_(data), origin_(file_offset), pos_(0), end_(size) {}

  // Absolute file offset of the next byte.
  uint64_t position() const { return origin_ + pos_; }
  uint64_t remaining() const { return end_ - pos_; }

  template <typename T>
  requires std::is_trivially_copyable_v<T> Status read(T* out, std::string_view what) {
    GRASPRT_RETURN_IF_ERROR(check(sizeof(T), what));
    std::memcpy(out, data_ + pos_, sizeof(T));
    pos_ += sizeof(T);
    return Status::ok();
  }
  // Points *out at the next n bytes and advances past them.
  Status take(uint64_t n, const std::byte** out, std::string_view what) {
    GRASPRT_RETURN_IF_ERROR(check(n, what));
    *out = data_ + pos_;
    pos_ += n;
    return Status::ok();
  }

 private:
  Status check(uint64_t n, std::string_view what) const {
    if (n <= end_ - pos_) return Status::ok();
    return make_error(ErrorCode::kCorruptFile,
                      std::string(what) + " at byte " + std::to_string(origin_ + pos_) + " needs " +
                          std::to_string(n) + " bytes, only " + std::to_string(end_ - pos_) +
                          " left in the section");
  }

  const std::byte* data_;
  uint64_t origin_;
  uint64_t pos_;
  uint64_t end_;
};

}  // namespace grasprt::weights
