#include "engine/rng.hpp"

#include <cmath>

namespace grasprt {
namespace {

constexpr uint32_t kM0 = 0xD2511F53u, kM1 = 0xCD9E8D57u;
constexpr uint32_t kW0 = 0x9E3779B9u, kW1 = 0xBB67AE85u;

inline void mulhilo(uint32_t a, uint32_t b, uint32_t* hi, uint32_t* lo) {
  const uint64_t p = static_cast<uint64_t>(a) * b;
  *hi = static_cast<uint32_t>(p >> 32);
  *lo = static_cast<uint32_t>(p);
}

double two_uniform_normal(uint32_t a, uint32_t b, uint32_t c, uint32_t d, double* second) {
  const uint64_t u1 = ((static_cast<uint64_t>(a) << 32) | b) >> 11;  // 53 bits
  const uint64_t u2 = ((static_cast<uint64_t>(c) << 32) | d) >> 11;
  // (0, 1]: never log(0).
  const double x = (static_cast<double>(u1) + 1.0) * (1.0 / 9007199254740992.0);
  const double y = static_cast<double>(u2) * (1.0 / 9007199254740992.0);
  const double r = std::sqrt(-2.0 * std::log(x));
  const double th = 2.0 * M_PI * y;
  *second = r * std::sin(th);
  return r * std::cos(th);
}

}  // namespace

std::array<uint32_t, 4> Philox::block(uint64_t counter) const {
  std::array<uint32_t, 4> c{static_cast<uint32_t>(counter), static_cast<uint32_t>(counter >> 32),
                            static_cast<uint32_t>(stream_), static_cast<uint32_t>(stream_ >> 32)};
  std::array<uint32_t, 2> k = key_;
  for (int round = 0; round < 10; ++round) {
    uint32_t hi0, lo0, hi1, lo1;
    mulhilo(kM0, c[0], &hi0, &lo0);
    mulhilo(kM1, c[2], &hi1, &lo1);
    c = {hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0};
    k[0] += kW0;
    k[1] += kW1;
  }
  return c;
}

uint32_t Philox::next_u32() {
  if (used_ == 4) {
    buf_ = block(counter_++);
    used_ = 0;
  }
  return buf_[static_cast<size_t>(used_++)];
}

uint32_t Philox::below(uint32_t n) {
  uint64_t m = static_cast<uint64_t>(next_u32()) * n;
  auto low = static_cast<uint32_t>(m);
  if (low < n) {
    const uint32_t threshold = (0u - n) % n;
    while (low < threshold) {
      m = static_cast<uint64_t>(next_u32()) * n;
      low = static_cast<uint32_t>(m);
    }
  }
  return static_cast<uint32_t>(m >> 32);
}

double Philox::normal() {
  if (has_spare_) {
    has_spare_ = false;
    return spare_;
  }
  const uint32_t a = next_u32(), b = next_u32(), c = next_u32(), d = next_u32();
  const double z = two_uniform_normal(a, b, c, d, &spare_);
  has_spare_ = true;
  return z;
}

void Philox::fill_normal(float* out, size_t n) const {
  // Block i gives elements 2i and 2i+1.
  for (size_t i = 0; i < n; i += 2) {
    const auto w = block(i / 2);
    double second;
    const double first = two_uniform_normal(w[0], w[1], w[2], w[3], &second);
    out[i] = static_cast<float>(first);
    if (i + 1 < n) out[i + 1] = static_cast<float>(second);
  }
}

void Philox::fill_uniform(float* out, size_t n, float lo, float hi) const {
  for (size_t i = 0; i < n; i += 4) {
    const auto w = block(i / 4);
    for (size_t j = 0; j < 4 && i + j < n; ++j) {
      const float u = static_cast<float>(w[j] >> 8) * (1.0f / 16777216.0f);
      out[i + j] = lo + (hi - lo) * u;
    }
  }
}

}  // namespace grasprt
