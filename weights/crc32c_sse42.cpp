// CRC32C with the SSE4.2 `crc32` instruction. One instruction handles 8 bytes
// with a latency of 3 cycles and a throughput of 1 per cycle, so three
// independent streams keep the unit busy; the streams are joined with the
// zero-feed operator (crc32c_tables.hpp).
#include <nmmintrin.h>

#include <cstring>

#include "weights/crc32c.hpp"
#include "weights/crc32c_tables.hpp"

namespace grasprt::weights {
namespace {

using namespace crc32c_detail;

constexpr size_t kLong = 8192;  // bytes per stream per long block
constexpr size_t kShort = 256;  // bytes per stream per short block
constexpr ShiftTables kShiftLong = make_shift_tables(kLong);
constexpr ShiftTables kShiftShort = make_shift_tables(kShort);

__attribute__((target("sse4.2"))) inline uint64_t load64(const unsigned char* p) {
  uint64_t w;
  std::memcpy(&w, p, 8);
  return w;
}

// Three streams of `block` bytes each; returns the joined register.
template <size_t kBlock>
__attribute__((target("sse4.2"))) inline uint32_t three_way(uint32_t c, const unsigned char* p,
                                                            const ShiftTables& shift_tables) {
  uint64_t c0 = c, c1 = 0, c2 = 0;
  const unsigned char* end = p + kBlock;
  do {
    c0 = _mm_crc32_u64(c0, load64(p));
    c1 = _mm_crc32_u64(c1, load64(p + kBlock));
    c2 = _mm_crc32_u64(c2, load64(p + 2 * kBlock));
    p += 8;
  } while (p < end);
  uint32_t r = shift(shift_tables, static_cast<uint32_t>(c0)) ^ static_cast<uint32_t>(c1);
  return shift(shift_tables, r) ^ static_cast<uint32_t>(c2);
}

}  // namespace

__attribute__((target("sse4.2"))) uint32_t crc32c_extend_sse42(uint32_t crc, const void* data,
                                                               size_t size) {
  const auto* p = static_cast<const unsigned char*>(data);
  uint32_t c = ~crc;
  // Align to 8 bytes so the word loads never straddle a cache line.
  while (size > 0 && (reinterpret_cast<uintptr_t>(p) & 7u) != 0) {
    c = _mm_crc32_u8(c, *p++);
    --size;
  }
  while (size >= 3 * kLong) {
    c = three_way<kLong>(c, p, kShiftLong);
    p += 3 * kLong;
    size -= 3 * kLong;
  }
  while (size >= 3 * kShort) {
    c = three_way<kShort>(c, p, kShiftShort);
    p += 3 * kShort;
    size -= 3 * kShort;
  }
  uint64_t c64 = c;
  while (size >= 8) {
    c64 = _mm_crc32_u64(c64, load64(p));
    p += 8;
    size -= 8;
  }
  c = static_cast<uint32_t>(c64);
  while (size-- > 0) c = _mm_crc32_u8(c, *p++);
  return ~c;
}

}  // namespace grasprt::weights
