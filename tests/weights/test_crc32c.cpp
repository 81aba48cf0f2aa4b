#include <gtest/gtest.h>

#include <cstring>
#include <string>
#include <vector>

#include "engine/cpu_features.hpp"
#include "engine/rng.hpp"
#include "weights/crc32c.hpp"

namespace grasprt::weights {
namespace {

std::vector<unsigned char> random_bytes(size_t n, uint64_t seed) {
  std::vector<unsigned char> v(n);
  Philox rng(seed);
  for (auto& c : v) c = static_cast<unsigned char>(rng.below(256));
  return v;
}

// Bitwise reference straight from the definition.
uint32_t crc_bitwise(const unsigned char* p, size_t n) {
  uint32_t c = 0xffffffffu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ ((c & 1u) ? 0x82f63b78u : 0u);
  }
  return ~c;
}

TEST(Crc32c, KnownVectors) {
  EXPECT_EQ(crc32c("123456789", 9), 0xE3069283u);
  EXPECT_EQ(crc32c("", 0), 0u);
  // RFC 3720 (iSCSI) B.4 test patterns.
  std::vector<unsigned char> zeros(32, 0), ones(32, 0xff), inc(32), dec(32);
  for (int i = 0; i < 32; ++i) {
    inc[static_cast<size_t>(i)] = static_cast<unsigned char>(i);
    dec[static_cast<size_t>(i)] = static_cast<unsigned char>(31 - i);
  }
  EXPECT_EQ(crc32c(zeros.data(), 32), 0x8A9136AAu);
  EXPECT_EQ(crc32c(ones.data(), 32), 0x62A8AB43u);
  EXPECT_EQ(crc32c(inc.data(), 32), 0x46DD794Eu);
  EXPECT_EQ(crc32c(dec.data(), 32), 0x113FDB5Cu);
  EXPECT_EQ(crc32c_extend_portable(0, "123456789", 9), 0xE3069283u);
}

TEST(Crc32c, AllPathsAgreeWithBitwiseAtEveryLengthAndAlignment) {
  ASSERT_TRUE(cpu_features().sse42)
      << "the test machine has SSE4.2; the hardware path must be tested";
  const auto data = random_bytes(3 * 8192 * 2 + 3 * 256 * 3 + 77, 7);
  // Lengths around the 3-way block boundaries and every misalignment.
  std::vector<size_t> lengths;
  for (size_t n = 0; n < 80; ++n) lengths.push_back(n);
  for (size_t n : {767u, 768u, 769u, 1536u, 24575u, 24576u, 24577u, 49152u, 50000u})
    lengths.push_back(n);
  for (size_t n : lengths) {
    for (size_t off = 0; off < 9; ++off) {
      if (off + n > data.size()) continue;
      const uint32_t want = crc_bitwise(data.data() + off, n);
      ASSERT_EQ(crc32c_extend_portable(0, data.data() + off, n), want)
          << "n=" << n << " off=" << off;
      ASSERT_EQ(crc32c_extend_sse42(0, data.data() + off, n), want) << "n=" << n << " off=" << off;
      ASSERT_EQ(crc32c(data.data() + off, n), want);
    }
  }
  EXPECT_STREQ(crc32c_implementation(), "sse4.2x3");
}

TEST(Crc32c, ExtendAndCombineSplitAnywhere) {
  const auto data = random_bytes(100000, 11);
  const uint32_t whole = crc32c(data.data(), data.size());
  for (size_t cut : {0u, 1u, 63u, 4096u, 24577u, 99999u, 100000u}) {
    const uint32_t a = crc32c(data.data(), cut);
    const uint32_t b = crc32c(data.data() + cut, data.size() - cut);
    EXPECT_EQ(crc32c_extend(a, data.data() + cut, data.size() - cut), whole) << cut;
    EXPECT_EQ(crc32c_combine(a, b, data.size() - cut), whole) << cut;
  }
}

}  // namespace
}  // namespace grasprt::weights
