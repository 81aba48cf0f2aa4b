// Portable, seeded random numbers: the same seed gives the same stream on
// every platform, compiler and thread count (no std:: distributions, whose
// output is implementation-defined).
//
// Philox4x32-10 counter-based generator: stream position = (seed, counter), so
// a parallel fill can give element i the value of counter i regardless of how
// the work is split.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace grasprt {

class Philox {
 public:
  explicit Philox(uint64_t seed, uint64_t stream = 0)
      : key_{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32)}, stream_(stream) {}

  // Four 32-bit words for block `counter`.
  std::array<uint32_t, 4> block(uint64_t counter) const;

  // Sequential interface.
  uint32_t next_u32();
  uint64_t next_u64() { return (static_cast<uint64_t>(next_u32()) << 32) | next_u32(); }
  // Uniform in [0, 1) with 24 random bits (exactly representable in f32).
  float uniform() { return static_cast<float>(next_u32() >> 8) * (1.0f / 16777216.0f); }
  // Uniform in [0, 1) with 53 random bits.
  double uniform_f64() {
    return static_cast<double>(next_u64() >> 11) * (1.0 / 9007199254740992.0);
  }
  // Uniform integer in [0, n), n > 0 (Lemire's unbiased multiply-shift).
  uint32_t below(uint32_t n);
  // Standard normal (Box-Muller on two 53-bit uniforms).
  double normal();

  // Fills `out` with N(0,1) / U[0,1) values; element i depends only on
  // (seed, stream, i).
  void fill_normal(float* out, size_t n) const;
  void fill_uniform(float* out, size_t n, float lo, float hi) const;

 private:
  std::array<uint32_t, 2> key_;
  uint64_t stream_;
  uint64_t counter_ = 0;
  std::array<uint32_t, 4> buf_{};
  int used_ = 4;
  bool has_spare_ = false;
  double spare_ = 0;
};

}  // namespace grasprt
