#include "engine/tensor.hpp"

#include <cassert>
#include <cstring>

namespace grasprt {
namespace {

// Reads one element as double: exact for every dtype except i64 beyond 2^53,
// which Tensor::to() documents.
double load_as_double(const std::byte* p, DType t) {
  switch (t) {
    case DType::kF32: {
      float v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case DType::kF64: {
      double v;
      std::memcpy(&v, p, 8);
      return v;
    }
    case DType::kBF16: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return bf16_to_f32(v);
    }
    case DType::kF16: {
      uint16_t v;
      std::memcpy(&v, p, 2);
      return f16_to_f32(v);
    }
    case DType::kI32: {
      int32_t v;
      std::memcpy(&v, p, 4);
      return v;
    }
    case DType::kI64: {
      int64_t v;
      std::memcpy(&v, p, 8);
      return static_cast<double>(v);
    }
    case DType::kI8:
      return static_cast<double>(static_cast<int8_t>(*p));
    case DType::kU8:
    case DType::kBool:
      return static_cast<double>(static_cast<uint8_t>(*p));
  }
  return 0;
}

void store_from_double(std::byte* p, DType t, double x) {
  switch (t) {
    case DType::kF32: {
      float v = static_cast<float>(x);
      std::memcpy(p, &v, 4);
      return;
    }
    case DType::kF64:
      std::memcpy(p, &x, 8);
      return;
    case DType::kBF16: {
      uint16_t v = f32_to_bf16(static_cast<float>(x));
      std::memcpy(p, &v, 2);
      return;
    }
    case DType::kF16: {
      uint16_t v = f32_to_f16(static_cast<float>(x));
      std::memcpy(p, &v, 2);
      return;
    }
    case DType::kI32: {
      int32_t v = static_cast<int32_t>(x);
      std::memcpy(p, &v, 4);
      return;
    }
    case DType::kI64: {
      int64_t v = static_cast<int64_t>(x);
      std::memcpy(p, &v, 8);
      return;
    }
    case DType::kI8:
      *p = static_cast<std::byte>(static_cast<int8_t>(x));
      return;
    case DType::kU8:
      *p = static_cast<std::byte>(static_cast<uint8_t>(x));
      return;
    case DType::kBool:
      *p = static_cast<std::byte>(x != 0 ? 1 : 0);
      return;
  }
}

// Calls fn(byte_offset_src, byte_offset_dst) for every element in row-major
// order of `shape`, with src strides `ss` and a contiguous destination.
template <typename Fn>
void for_each_element(const Shape& shape, const std::array<int64_t, kMaxRank>& ss, size_t esize,
                      Fn&& fn) {
  const int rank = shape.rank();
  const int64_t n = shape.numel();
  std::array<int64_t, kMaxRank> idx{};
  int64_t src = 0;
  for (int64_t k = 0; k < n; ++k) {
    fn(static_cast<size_t>(src) * esize, static_cast<size_t>(k) * esize);
    for (int d = rank - 1; d >= 0; --d) {
      const auto du = static_cast<size_t>(d);
      if (++idx[du] < shape[d]) {
        src += ss[du];
        break;
      }
      src -= ss[du] * (shape[d] - 1);
      idx[du] = 0;
    }
  }
}

}  // namespace

Result<Tensor> Tensor::empty(const Shape& shape, DType dtype) {
  GRASPRT_ASSIGN_OR_RETURN(int64_t n, shape.checked_numel());
  size_t bytes = 0;
  if (__builtin_mul_overflow(static_cast<size_t>(n), dtype_size(dtype), &bytes)) {
    return make_error(ErrorCode::kOutOfRange, "byte size of " + shape.to_string() + " overflows");
  }
  GRASPRT_ASSIGN_OR_RETURN(AlignedBuffer buf, AlignedBuffer::allocate(bytes));
  auto owner = std::make_shared<AlignedBuffer>(std::move(buf));
  Tensor t;
  t.data_ = owner->data();
  t.owner_ = std::move(owner);
  t.shape_ = shape;
  t.strides_ = shape.contiguous_strides();
  t.dtype_ = dtype;
  t.owning_ = true;
  return t;
}

Result<Tensor> Tensor::zeros(const Shape& shape, DType dtype) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, empty(shape, dtype));
  if (t.nbytes() > 0) std::memset(t.data_, 0, t.nbytes());
  return t;
}

Tensor Tensor::borrow(void* data, const Shape& shape, DType dtype,
                      std::shared_ptr<const void> keepalive) {
  Tensor t;
  t.data_ = data;
  t.owner_ = std::move(keepalive);
  t.shape_ = shape;
  t.strides_ = shape.contiguous_strides();
  t.dtype_ = dtype;
  return t;
}

Tensor Tensor::borrow(const void* data, const Shape& shape, DType dtype,
                      std::shared_ptr<const void> keepalive) {
  Tensor t = borrow(const_cast<void*>(data), shape, dtype, std::move(keepalive));
  t.read_only_ = true;
  return t;
}

bool Tensor::is_contiguous() const {
  const auto expect = shape_.contiguous_strides();
  for (int i = 0; i < rank(); ++i) {
    const auto iu = static_cast<size_t>(i);
    if (shape_[i] != 1 && strides_[iu] != expect[iu]) return false;
  }
  return true;
}

void Tensor::check_type([[maybe_unused]] DType t) const {
  assert(t == dtype_ && "tensor dtype mismatch");
}

Result<Tensor> Tensor::reshape(const Shape& shape) const {
  if (!is_contiguous())
    return make_error(ErrorCode::kInvalidArgument, "reshape of a non-contiguous " + describe());
  GRASPRT_ASSIGN_OR_RETURN(int64_t n, shape.checked_numel());
  if (n != numel()) {
    return make_error(ErrorCode::kShapeMismatch,
                      "cannot reshape " + shape_.to_string() + " to " + shape.to_string());
  }
  Tensor t = *this;
  t.shape_ = shape;
  t.strides_ = shape.contiguous_strides();
  return t;
}

Result<Tensor> Tensor::narrow(int axis, int64_t start, int64_t length) const {
  if (axis < 0) axis += rank();
  if (axis < 0 || axis >= rank())
    return make_error(ErrorCode::kOutOfRange, "narrow axis out of range for " + describe());
  if (start < 0 || length < 0 || start > shape_[axis] - length) {
    return make_error(ErrorCode::kOutOfRange, "narrow [" + std::to_string(start) + ", +" +
                                                  std::to_string(length) + ") outside axis " +
                                                  std::to_string(axis) + " of " + describe());
  }
  Tensor t = *this;
  t.shape_[axis] = length;
  t.data_ = static_cast<std::byte*>(data_) +
            static_cast<ptrdiff_t>(start * strides_[static_cast<size_t>(axis)]) *
                static_cast<ptrdiff_t>(dtype_size(dtype_));
  return t;
}

Result<Tensor> Tensor::select(int64_t index) const {
  if (rank() == 0) return make_error(ErrorCode::kOutOfRange, "select on a rank-0 tensor");
  GRASPRT_ASSIGN_OR_RETURN(Tensor n, narrow(0, index, 1));
  Tensor t = n;
  std::array<int64_t, kMaxRank> st{};
  std::array<int64_t, kMaxRank> d{};
  for (int i = 1; i < rank(); ++i) {
    d[static_cast<size_t>(i - 1)] = shape_[i];
    st[static_cast<size_t>(i - 1)] = strides_[static_cast<size_t>(i)];
  }
  GRASPRT_ASSIGN_OR_RETURN(t.shape_, Shape::from(d.data(), rank() - 1));
  t.strides_ = st;
  return t;
}

Result<Tensor> Tensor::permute(const std::array<int, kMaxRank>& perm, int r) const {
  if (r != rank())
    return make_error(ErrorCode::kInvalidArgument,
                      "permute needs " + std::to_string(rank()) + " axes");
  Tensor t = *this;
  unsigned seen = 0;
  for (int i = 0; i < r; ++i) {
    const int p = perm[static_cast<size_t>(i)];
    if (p < 0 || p >= r || (seen >> p) & 1u)
      return make_error(ErrorCode::kInvalidArgument, "permute: not a permutation");
    seen |= 1u << p;
    t.shape_[i] = shape_[p];
    t.strides_[static_cast<size_t>(i)] = strides_[static_cast<size_t>(p)];
  }
  return t;
}

Status Tensor::copy_from(const Tensor& src) {
  if (read_only_)
    return make_error(ErrorCode::kInvalidArgument, "copy into a read-only " + describe());
  if (!(src.shape_ == shape_) || src.dtype_ != dtype_) {
    return make_error(ErrorCode::kShapeMismatch,
                      "copy from " + src.describe() + " into " + describe());
  }
  const size_t es = dtype_size(dtype_);
  if (is_contiguous() && src.is_contiguous()) {
    if (nbytes()) std::memmove(data_, src.data_, nbytes());
    return Status::ok();
  }
  // Strided destination: gather into a contiguous temporary, then scatter.
  GRASPRT_ASSIGN_OR_RETURN(Tensor tmp, src.clone());
  const auto* s = static_cast<const std::byte*>(tmp.data_);
  auto* d = static_cast<std::byte*>(data_);
  for_each_element(shape_, strides_, es,
                   [&](size_t dst_strided, size_t k) { std::memcpy(d + dst_strided, s + k, es); });
  return Status::ok();
}

Result<Tensor> Tensor::clone() const {
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, empty(shape_, dtype_));
  const size_t es = dtype_size(dtype_);
  const auto* s = static_cast<const std::byte*>(data_);
  auto* d = static_cast<std::byte*>(t.data_);
  if (is_contiguous()) {
    if (nbytes()) std::memcpy(d, s, nbytes());
  } else {
    for_each_element(shape_, strides_, es,
                     [&](size_t so, size_t dof) { std::memcpy(d + dof, s + so, es); });
  }
  return t;
}

Result<Tensor> Tensor::to(DType dtype) const {
  GRASPRT_ASSIGN_OR_RETURN(Tensor src, clone());
  if (dtype == dtype_) return src;
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, empty(shape_, dtype));
  const size_t si = dtype_size(dtype_), di = dtype_size(dtype);
  const auto* s = static_cast<const std::byte*>(src.data_);
  auto* d = static_cast<std::byte*>(t.data_);
  const int64_t n = numel();
  for (int64_t i = 0; i < n; ++i) {
    const auto iu = static_cast<size_t>(i);
    store_from_double(d + iu * di, dtype, load_as_double(s + iu * si, dtype_));
  }
  return t;
}

std::string Tensor::describe() const {
  std::string s(dtype_name(dtype_));
  s += shape_.to_string();
  s += is_contiguous() ? " contiguous" : " strided";
  s += owning_ ? " owning" : " borrowed";
  return s;
}

}  // namespace grasprt
