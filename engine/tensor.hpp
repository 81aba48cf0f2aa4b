// Tensor: a typed, strided view of bytes that it owns or borrows.
//
// Layout: shape + strides in elements; row-major (C order) when contiguous.
// Ownership: an owning tensor holds a 64-byte aligned AlignedBuffer; a borrowed
// tensor points into memory that someone else keeps alive (a memory-mapped
// weights file, a workspace slot, a caller's array). Copying a Tensor copies
// the view, never the bytes; views share the storage. `keepalive` pins the
// owner (e.g. the mapped file) for as long as any view exists.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "engine/aligned_buffer.hpp"
#include "engine/dtype.hpp"
#include "engine/shape.hpp"
#include "engine/status.hpp"

namespace grasprt {

class Tensor {
 public:
  Tensor() = default;

  // Allocates contiguous, uninitialised (or zeroed) storage.
  static Result<Tensor> empty(const Shape& shape, DType dtype);
  static Result<Tensor> zeros(const Shape& shape, DType dtype);
  // Borrows `data` (contiguous, row-major). `keepalive` may be null when the
  // caller guarantees the memory outlives every view.
  static Tensor borrow(void* data, const Shape& shape, DType dtype,
                       std::shared_ptr<const void> keepalive = nullptr);
  static Tensor borrow(const void* data, const Shape& shape, DType dtype,
                       std::shared_ptr<const void> keepalive = nullptr);

  bool defined() const { return data_ != nullptr || shape_.numel() == 0; }
  DType dtype() const { return dtype_; }
  const Shape& shape() const { return shape_; }
  int rank() const { return shape_.rank(); }
  int64_t dim(int i) const { return shape_[i < 0 ? i + rank() : i]; }
  int64_t stride(int i) const { return strides_[static_cast<size_t>(i < 0 ? i + rank() : i)]; }
  int64_t numel() const { return shape_.numel(); }
  size_t nbytes() const { return static_cast<size_t>(numel()) * dtype_size(dtype_); }
  bool is_contiguous() const;
  bool owns_storage() const { return owner_ != nullptr && owning_; }
  bool read_only() const { return read_only_; }

  // Raw pointers to element 0 of the view.
  void* raw() { return data_; }
  const void* raw() const { return data_; }
  // Typed pointers; the dtype must match (checked in debug builds).
  template <typename T>
  T* data() {
    check_type(dtype_of<T>::value);
    return static_cast<T*>(data_);
  }
  template <typename T>
  const T* data() const {
    check_type(dtype_of<T>::value);
    return static_cast<const T*>(data_);
  }

  // ---- views (no copies) ----
  // Same elements, new shape; needs a contiguous tensor and equal numel.
  Result<Tensor> reshape(const Shape& shape) const;
  // Elements [start, start + length) along `axis`.
  Result<Tensor> narrow(int axis, int64_t start, int64_t length) const;
  // Index `index` along axis 0, dropping that axis.
  Result<Tensor> select(int64_t index) const;
  // Reorders axes: perm[i] is the source axis of result axis i.
  Result<Tensor> permute(const std::array<int, kMaxRank>& perm, int rank) const;

  // Deep copy into a new contiguous owning tensor (same dtype).
  Result<Tensor> clone() const;
  // Copies elements from `src` (same shape and dtype, any strides).
  Status copy_from(const Tensor& src);
  // Deep copy converted to `dtype`: floats round to nearest even, floats to
  // integers truncate, i64 magnitudes above 2^53 lose low bits.
  Result<Tensor> to(DType dtype) const;

  std::string describe() const;  // "f32[2, 3] contiguous owning"

 private:
  void check_type(DType t) const;

  std::shared_ptr<const void> owner_;  // keeps storage alive
  void* data_ = nullptr;
  Shape shape_;
  std::array<int64_t, kMaxRank> strides_{};
  DType dtype_ = DType::kF32;
  bool owning_ = false;
  bool read_only_ = false;
};

}  // namespace grasprt
