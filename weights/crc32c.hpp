// CRC32C (Castagnoli, reflected polynomial 0x82F63B78), the checksum of every
// .grw header and tensor (docs/weights-format.md section 1).
//
// The implementation is chosen once, on first use: the SSE4.2 `crc32`
// instruction with three interleaved streams where the CPU has it, otherwise
// a portable slicing-by-8 table. Both give identical results.
#pragma once

#include <cstddef>
#include <cstdint>

namespace grasprt::weights {

// CRC32C of `size` bytes: crc32c("123456789", 9) == 0xE3069283.
uint32_t crc32c(const void* data, size_t size);

// Continues a CRC: crc32c_extend(crc32c(a), b) == crc32c(a || b).
uint32_t crc32c_extend(uint32_t crc, const void* data, size_t size);

// CRC of a || b from crc32c(a), crc32c(b) and b's length (for splitting one
// range across threads); O(log size_b).
uint32_t crc32c_combine(uint32_t crc_a, uint32_t crc_b, uint64_t size_b);

// Name of the implementation crc32c() uses: "sse4.2x3" or "portable".
const char* crc32c_implementation();

// The individual paths, for tests and benchmarks. They continue `crc` like
// crc32c_extend. crc32c_extend_sse42 must only run where the CPU has SSE4.2.
uint32_t crc32c_extend_portable(uint32_t crc, const void* data, size_t size);
uint32_t crc32c_extend_sse42(uint32_t crc, const void* data, size_t size);

}  // namespace grasprt::weights
