// Shapes and strides of up to kMaxRank dimensions (the weights file allows 8;
// models use at most 5: N, C, D, H, W).
#pragma once

#include <array>
#include <cstdint>
#include <initializer_list>
#include <string>

#include "engine/status.hpp"

namespace grasprt {

inline constexpr int kMaxRank = 8;

class Shape {
 public:
  Shape() = default;
  Shape(std::initializer_list<int64_t> dims);  // asserts rank <= kMaxRank
  // Checked construction from untrusted dims: rank and non-negativity.
  static Result<Shape> from(const int64_t* dims, int rank);

  int rank() const { return rank_; }
  int64_t operator[](int i) const { return dims_[static_cast<size_t>(i)]; }
  int64_t& operator[](int i) { return dims_[static_cast<size_t>(i)]; }
  const int64_t* data() const { return dims_.data(); }
  // Product of dims (1 for rank 0). Callers building from untrusted input
  // use checked_numel instead.
  int64_t numel() const;
  // Fails with kOutOfRange if the product overflows int64.
  Result<int64_t> checked_numel() const;
  // Row-major (C order) strides, in elements.
  std::array<int64_t, kMaxRank> contiguous_strides() const;
  std::string to_string() const;  // "[2, 3, 4]"

  friend bool operator==(const Shape& a, const Shape& b);

 private:
  std::array<int64_t, kMaxRank> dims_{};
  int rank_ = 0;
};

}  // namespace grasprt
