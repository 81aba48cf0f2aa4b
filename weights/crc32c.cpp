#include "weights/crc32c.hpp"

#include <cstring>

#include "engine/cpu_features.hpp"
#include "weights/crc32c_tables.hpp"

namespace grasprt::weights {
namespace {

using crc32c_detail::kSlicing;

using ExtendFn = uint32_t (*)(uint32_t, const void*, size_t);

ExtendFn choose() {
  return cpu_features().sse42 ? &crc32c_extend_sse42 : &crc32c_extend_portable;
}
// Chosen once; immutable afterwards.
ExtendFn implementation() {
  static const ExtendFn fn = choose();
  return fn;
}

}  // namespace

uint32_t crc32c_extend_portable(uint32_t crc, const void* data, size_t size) {
  const auto* p = static_cast<const unsigned char*>(data);
  uint32_t c = ~crc;
  while (size >= 8) {
    uint64_t w;
    std::memcpy(&w, p, 8);  // little-endian host (the format is little-endian)
    w ^= c;
    c = kSlicing[7][w & 0xffu] ^ kSlicing[6][(w >> 8) & 0xffu] ^ kSlicing[5][(w >> 16) & 0xffu] ^
        kSlicing[4][(w >> 24) & 0xffu] ^ kSlicing[3][(w >> 32) & 0xffu] ^
        kSlicing[2][(w >> 40) & 0xffu] ^ kSlicing[1][(w >> 48) & 0xffu] ^ kSlicing[0][w >> 56];
    p += 8;
    size -= 8;
  }
  while (size-- > 0) c = (c >> 8) ^ kSlicing[0][(c ^ *p++) & 0xffu];
  return ~c;
}

uint32_t crc32c_extend(uint32_t crc, const void* data, size_t size) {
  return implementation()(crc, data, size);
}

uint32_t crc32c(const void* data, size_t size) {
  return crc32c_extend(0, data, size);
}

uint32_t crc32c_combine(uint32_t crc_a, uint32_t crc_b, uint64_t size_b) {
  // crc(a||b) = zeros(size_b) * crc(a)  ^  crc(b), in inverted-register form;
  // the inversions of the two halves cancel except through the operator.
  const crc32c_detail::Matrix m = crc32c_detail::zeros_operator(size_b);
  return crc32c_detail::apply(m, crc_a) ^ crc_b;
}

const char* crc32c_implementation() {
  return implementation() == &crc32c_extend_sse42 ? "sse4.2x3" : "portable";
}

}  // namespace grasprt::weights
