// Test helpers that edit .grw bytes in place: locate header fields of a given
// tensor entry and re-seal the header CRC so that a test reaches the one rule
// it targets instead of failing the checksum first.
#pragma once

#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include "weights/crc32c.hpp"
#include "weights/format.hpp"

namespace grasprt::weights::testing {

using Bytes = std::vector<std::byte>;

template <typename T>
T get_at(const Bytes& b, size_t at) {
  T v;
  std::memcpy(&v, b.data() + at, sizeof(T));
  return v;
}
template <typename T>
void put_at(Bytes* b, size_t at, T v) {
  std::memcpy(b->data() + at, &v, sizeof(T));
}

inline void reseal_header(Bytes* b) {
  const auto header_bytes = get_at<uint64_t>(*b, preamble::kHeaderBytes);
  put_at<uint32_t>(b, preamble::kHeaderCrc, 0);
  put_at<uint32_t>(b, preamble::kHeaderCrc, crc32c(b->data(), header_bytes));
}

// Byte positions of the fields of tensor entry `index`.
struct TensorFields {
  size_t name_len, name, dtype, rank, dims, offset, byte_length, crc;
};
inline TensorFields tensor_fields(const Bytes& b, size_t index) {
  size_t at = static_cast<size_t>(get_at<uint64_t>(b, preamble::kTableOffset));
  for (size_t i = 0;; ++i) {
    TensorFields f{};
    f.name_len = at;
    f.name = at + 2;
    f.dtype = f.name + get_at<uint16_t>(b, at);
    f.rank = f.dtype + 2;
    f.dims = f.rank + 2;
    f.offset = f.dims + 8 * get_at<uint8_t>(b, f.rank);
    f.byte_length = f.offset + 8;
    f.crc = f.byte_length + 8;
    if (i == index) return f;
    at = f.crc + 4;
  }
}

}  // namespace grasprt::weights::testing
