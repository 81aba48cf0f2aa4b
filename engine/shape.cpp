#include "engine/shape.hpp"

#include <cassert>

namespace grasprt {

Shape::Shape(std::initializer_list<int64_t> dims) {
  assert(dims.size() <= static_cast<size_t>(kMaxRank));
  for (int64_t d : dims) dims_[static_cast<size_t>(rank_++)] = d;
}

Result<Shape> Shape::from(const int64_t* dims, int rank) {
  if (rank < 0 || rank > kMaxRank) {
    return make_error(ErrorCode::kOutOfRange, "rank " + std::to_string(rank) + " outside [0, " +
                                                  std::to_string(kMaxRank) + "]");
  }
  Shape s;
  s.rank_ = rank;
  for (int i = 0; i < rank; ++i) {
    if (dims[i] < 0)
      return make_error(ErrorCode::kOutOfRange, "negative dimension " + std::to_string(dims[i]));
    s.dims_[static_cast<size_t>(i)] = dims[i];
  }
  return s;
}

int64_t Shape::numel() const {
  int64_t n = 1;
  for (int i = 0; i < rank_; ++i) n *= dims_[static_cast<size_t>(i)];
  return n;
}

Result<int64_t> Shape::checked_numel() const {
  int64_t n = 1;
  for (int i = 0; i < rank_; ++i) {
    if (__builtin_mul_overflow(n, dims_[static_cast<size_t>(i)], &n)) {
      return make_error(ErrorCode::kOutOfRange,
                        "element count of " + to_string() + " overflows int64");
    }
  }
  return n;
}

std::array<int64_t, kMaxRank> Shape::contiguous_strides() const {
  std::array<int64_t, kMaxRank> s{};
  int64_t acc = 1;
  for (int i = rank_ - 1; i >= 0; --i) {
    s[static_cast<size_t>(i)] = acc;
    acc *= dims_[static_cast<size_t>(i)];
  }
  return s;
}

std::string Shape::to_string() const {
  std::string s = "[";
  for (int i = 0; i < rank_; ++i) {
    if (i) s += ", ";
    s += std::to_string(dims_[static_cast<size_t>(i)]);
  }
  return s + "]";
}

bool operator==(const Shape& a, const Shape& b) {
  if (a.rank_ != b.rank_) return false;
  for (int i = 0; i < a.rank_; ++i)
    if (a.dims_[static_cast<size_t>(i)] != b.dims_[static_cast<size_t>(i)]) return false;
  return true;
}

}  // namespace grasprt
