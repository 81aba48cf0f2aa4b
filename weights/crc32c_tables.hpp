// Compile-time tables shared by the CRC32C paths (weights/crc32c*.cpp).
//
// The CRC register (without the initial/final inversion) is linear over
// GF(2), so "feed N zero bytes" is a 32x32 bit matrix. The 3-way hardware path
// runs three independent streams and joins them with that operator, applied
// through four 256-entry tables (one per register byte).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace grasprt::weights::crc32c_detail {

inline constexpr uint32_t kPoly = 0x82F63B78u;  // reflected 0x1EDC6F41

// Slicing-by-8: table[k][b] = register after feeding byte b then k zero bytes.
constexpr std::array<std::array<uint32_t, 256>, 8> make_slicing_tables() {
  std::array<std::array<uint32_t, 256>, 8> t{};
  for (uint32_t b = 0; b < 256; ++b) {
    uint32_t c = b;
    for (int i = 0; i < 8; ++i) c = (c >> 1) ^ ((c & 1u) ? kPoly : 0u);
    t[0][b] = c;
  }
  for (size_t k = 1; k < 8; ++k)
    for (size_t b = 0; b < 256; ++b) t[k][b] = (t[k - 1][b] >> 8) ^ t[0][t[k - 1][b] & 0xffu];
  return t;
}
inline constexpr auto kSlicing = make_slicing_tables();

// A GF(2) 32x32 matrix as its 32 columns (column j = image of bit j).
using Matrix = std::array<uint32_t, 32>;

constexpr uint32_t apply(const Matrix& m, uint32_t v) {
  uint32_t r = 0;
  for (int j = 0; v != 0; ++j, v >>= 1)
    if (v & 1u) r ^= m[static_cast<size_t>(j)];
  return r;
}
constexpr Matrix multiply(const Matrix& a, const Matrix& b) {
  Matrix r{};
  for (size_t j = 0; j < 32; ++j) r[j] = apply(a, b[j]);
  return r;
}
// Operator that feeds one zero byte into the register.
constexpr Matrix zero_byte_operator() {
  Matrix bit{};  // one zero bit
  bit[0] = kPoly;
  for (size_t j = 1; j < 32; ++j) bit[j] = 1u << (j - 1);
  Matrix m = multiply(bit, bit);  // 2 bits
  m = multiply(m, m);             // 4 bits
  return multiply(m, m);          // 8 bits
}
// Operator that feeds `bytes` zero bytes (square-and-multiply).
constexpr Matrix zeros_operator(uint64_t bytes) {
  Matrix result{};
  for (size_t j = 0; j < 32; ++j) result[j] = 1u << j;
  Matrix power = zero_byte_operator();
  while (bytes != 0) {
    if (bytes & 1u) result = multiply(power, result);
    power = multiply(power, power);
    bytes >>= 1;
  }
  return result;
}

using ShiftTables = std::array<std::array<uint32_t, 256>, 4>;
constexpr ShiftTables make_shift_tables(uint64_t bytes) {
  const Matrix m = zeros_operator(bytes);
  ShiftTables t{};
  for (size_t k = 0; k < 4; ++k)
    for (uint32_t b = 0; b < 256; ++b) t[k][b] = apply(m, b << (8 * k));
  return t;
}
inline uint32_t shift(const ShiftTables& t, uint32_t c) {
  return t[0][c & 0xffu] ^ t[1][(c >> 8) & 0xffu] ^ t[2][(c >> 16) & 0xffu] ^ t[3][c >> 24];
}

}  // namespace grasprt::weights::crc32c_detail
