#include "kernels/linear.hpp"

#include <algorithm>
#include <string>

#include "engine/threads.hpp"
#include "kernels/gemm_driver.hpp"
#include "kernels/gemm_transpose.hpp"
#include "kernels/gemm_ukernel_rows.hpp"

#include "kernels/tensor_args.hpp"

namespace grasprt::kernels {
namespace {

constexpr const char* kOp = "linear";

// Rows of a [..., features] tensor whose last dim must be `features`.
Result<int64_t> rows_of(const Tensor& t, int64_t features, const char* name) {
  if (t.rank() < 1 || t.dim(-1) != features)
    return make_error(ErrorCode::kShapeMismatch,
                      std::string(kOp) + ": " + name + " has shape " + t.shape().to_string() +
                          ", expected last dim " + std::to_string(features));
  return t.numel() / (features > 0 ? features : 1);
}

Shape with_last(const Shape& s, int64_t last) {
  Shape r = s;
  r[s.rank() - 1] = last;
  return r;
}

template <typename T>
Status ref_forward(const Tensor& x, const Tensor& w, const Tensor& b, Tensor& y, int64_t rows) {
  const int64_t in = w.dim(1), out = w.dim(0);
  BasicGemmOutput<T> c{y.data<T>(), out};
  c.col_bias = b.defined() && b.numel() > 0 ? b.data<T>() : nullptr;
  return gemm_ref(BasicMatrixView<T>::row_major(x.data<T>(), rows, in),
                  BasicMatrixView<T>::row_major(w.data<T>(), out, in).transposed(), c);
}

template <typename T>
Status ref_vjp(const Tensor& dy, const Tensor& w, Tensor& dx, int64_t rows) {
  const int64_t in = w.dim(1), out = w.dim(0);
  return gemm_ref(BasicMatrixView<T>::row_major(dy.data<T>(), rows, out),
                  BasicMatrixView<T>::row_major(w.data<T>(), out, in),
                  BasicGemmOutput<T>{dx.data<T>(), in});
}

// The VJP's B operand W [out, in] read from the forward's pack of W^T (a
// right operand: K = in in blocks of kGemmKc, panels of nr output features),
// so no second copy of W is resident. X(i, o) = W[o, i]: each nr x nr tile
// of the pack ([in rows][out columns], contiguous) is transposed into the B
// panel (contiguous too) in registers (kernels/gemm_transpose.hpp).
struct TransposedRightPack {
  const float* data;
  int64_t padded_out;  // the pack's padded outer (out rounded up to nr)
  int64_t in;          // the pack's depth
  int nr;              // its panel width (the same microkernel, so == w)
  const TransposeKernel* tk;
};

void pack_transposed_right(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                           float* dst) {
  const auto* s = static_cast<const TransposedRightPack*>(ctx);
  const int nr = s->nr;  // == w; x0 and k0 are multiples of it, kGemmKc of k0
  for (int64_t p = 0; p * w < xc; ++p) {
    const int64_t i0 = x0 + p * w;  // one K block of the pack holds [i0, i0 + w)
    const int n = static_cast<int>(std::min<int64_t>(w, xc - p * w));
    const int64_t kb0 = i0 / kGemmKc * kGemmKc;
    const int64_t kcb = std::min(kGemmKc, s->in - kb0);
    float* d = dst + p * kc * w;
    for (int64_t o = k0; o < k0 + kc; o += nr) {
      const float* tile = s->data + kb0 * s->padded_out + (o / nr) * kcb * nr + (i0 - kb0) * nr;
      const int rows = static_cast<int>(std::min<int64_t>(nr, k0 + kc - o));
      // Pack rows i >= n belong to the next panel (or lie past the pack): not read.
      transpose_region(*s->tk, tile, nr, n, rows, d + (o - k0) * w, w, w);
      // The next panel's tile (i0 + nr) is the next nr x nr floats of the
      // pack, but the tiles of one panel lie kcb * nr floats apart (a page
      // or more), so the hardware prefetchers restart at every tile: fetch
      // it now, a panel's compute ahead (-13 % at 1024 x 320 x 2560).
      if (i0 + nr < kb0 + kcb) {
        const float* next = tile + nr * nr;
        for (int64_t l = 0; l < int64_t{nr} * rows; l += 16) __builtin_prefetch(next + l, 0, 3);
      }
    }
  }
}

}  // namespace

Result<Linear> Linear::create(const Tensor& weight_in, const Tensor& bias, KernelPath path,
                              bool with_vjp, WeightPrecision precision, VjpWeights vjp_weights) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool ref = p == KernelPath::kReference;
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(weight_in, kOp, "weight", ref));
  Tensor weight = weight_in;
  if (precision == WeightPrecision::kBf16) {
    GRASPRT_ASSIGN_OR_RETURN(weight, bf16_rounded(weight_in));
  }
  if (weight.rank() != 2)
    return make_error(ErrorCode::kShapeMismatch, std::string(kOp) + ": weight has shape " +
                                                     weight.shape().to_string() +
                                                     ", expected [out, in]");
  Linear l;
  l.path_ = p;
  l.out_ = weight.dim(0);
  l.in_ = weight.dim(1);
  l.weight_ = weight;
  l.with_vjp_ = with_vjp;
  if (bias.defined() && (bias.raw() != nullptr || bias.numel() > 0)) {
    GRASPRT_RETURN_IF_ERROR(check_float_tensor(bias, kOp, "bias", ref));
    GRASPRT_RETURN_IF_ERROR(check_same_dtype(weight, bias, kOp, "weight", "bias"));
    GRASPRT_RETURN_IF_ERROR(check_shape(bias, Shape{l.out_}, kOp, "bias"));
    l.bias_ = bias;
  }
  if (!ref) {
    const MatrixView w = MatrixView::row_major(weight.data<float>(), l.out_, l.in_);
    GRASPRT_ASSIGN_OR_RETURN(l.wt_,
                             PackedOperand::pack(w.transposed(), PackedOperand::Side::kRight, p));
    if (with_vjp &&
        resident_vjp(vjp_weights, sizeof(float) * static_cast<size_t>(l.in_ * l.out_))) {
      GRASPRT_ASSIGN_OR_RETURN(l.w_, PackedOperand::pack(w, PackedOperand::Side::kRight, p));
    }
    if (precision == WeightPrecision::kBf16 && p == KernelPath::kAvx512 && bf16_gemm_available()) {
      GRASPRT_ASSIGN_OR_RETURN(
          l.wt16_, PackedBf16Operand::pack(w.transposed(), PackedOperand::Side::kRight));
      l.use_bf16_ = true;
    }
  }
  return l;
}

size_t Linear::scratch_bytes(int64_t rows) const {
  if (path_ == KernelPath::kReference) return 0;
  const size_t f = use_bf16_ ? gemm_bf16_scratch_bytes(rows, out_, in_, false, true, num_threads())
                             : gemm_scratch_bytes(rows, out_, in_, false, true, path_);
  size_t b = 0;
  if (with_vjp_ && w_.bytes() > 0)
    b = gemm_scratch_bytes(rows, in_, out_, false, true, path_);
  else if (with_vjp_)
    b = gemm_driver_scratch_bytes(wt_.ukernel(), rows, in_, out_, false, false, num_threads());
  return f > b ? f : b;
}

Status Linear::forward(const Tensor& x, Tensor& y, ScratchArena* scratch) const {
  const bool ref = path_ == KernelPath::kReference;
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(x, kOp, "x", ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(y, kOp, "y", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(x, weight_, kOp, "x", "weight"));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(y, weight_, kOp, "y", "weight"));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t rows, rows_of(x, in_, "x"));
  GRASPRT_RETURN_IF_ERROR(check_shape(y, with_last(x.shape(), out_), kOp, "y"));
  if (ref) {
    if (x.dtype() == DType::kF64) return ref_forward<double>(x, weight_, bias_, y, rows);
    return ref_forward<float>(x, weight_, bias_, y, rows);
  }
  GemmOutput c{y.data<float>(), out_};
  c.col_bias = bias_.defined() && bias_.numel() > 0 ? bias_.data<float>() : nullptr;
  if (use_bf16_) {
    const size_t need = gemm_bf16_scratch_bytes(rows, out_, in_, false, true, num_threads());
    AlignedBuffer own;
    GRASPRT_ASSIGN_OR_RETURN(std::byte * buf, take_scratch(scratch, need, &own, kOp));
    // X(row, k) = x[row, k], panels moved by the ISA's register transpose.
    StridedX sx{x.data<float>(), in_, 1, wt_.ukernel().transpose};
    gemm_drive_bf16(rows, out_, in_, Bf16OperandSource{nullptr, 0, pack_strided, &sx},
                    Bf16OperandSource{wt16_.data(), wt16_.padded_outer()}, c, buf);
    return Status::ok();
  }
  return gemm(MatrixView::row_major(x.data<float>(), rows, in_), wt_, c, scratch);
}

Status Linear::vjp_input(const Tensor& dy, Tensor& dx, ScratchArena* scratch) const {
  const bool ref = path_ == KernelPath::kReference;
  if (!ref && !with_vjp_)
    return make_error(ErrorCode::kInvalidArgument,
                      "linear: vjp_input needs create(..., with_vjp = true)");
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(dy, kOp, "dy", ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(dx, kOp, "dx", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(dy, weight_, kOp, "dy", "weight"));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(dx, weight_, kOp, "dx", "weight"));
  GRASPRT_ASSIGN_OR_RETURN(const int64_t rows, rows_of(dy, out_, "dy"));
  GRASPRT_RETURN_IF_ERROR(check_shape(dx, with_last(dy.shape(), in_), kOp, "dx"));
  if (ref) {
    if (dy.dtype() == DType::kF64) return ref_vjp<double>(dy, weight_, dx, rows);
    return ref_vjp<float>(dy, weight_, dx, rows);
  }
  if (w_.bytes() > 0)  // VjpWeights::kResident
    return gemm(MatrixView::row_major(dy.data<float>(), rows, out_), w_,
                GemmOutput{dx.data<float>(), in_}, scratch);
  const GemmUkernel& uk = wt_.ukernel();
  const size_t need = gemm_driver_scratch_bytes(uk, rows, in_, out_, false, false, num_threads());
  AlignedBuffer own;
  GRASPRT_ASSIGN_OR_RETURN(std::byte * buf, take_scratch(scratch, need, &own, kOp));
  StridedX sx;
  const TransposedRightPack src{wt_.data(), wt_.padded_outer(), in_, uk.nr, uk.transpose};
  // dy's rows run along K (out): the microkernel reads them in place where
  // it can (no per-call transpose of dy into panels). Then only W is packed
  // per call, so split N: no transpose is done by both threads. Where dy is
  // packed too (no in-place kernel, or rows that share an L1 set): a split
  // over N makes every thread pack all of dy (rows x out), one over M makes
  // every thread transpose all of W (out x in); both are the same vector
  // transpose, so split the side that duplicates less. Sharing one
  // transposed B block between the threads (team_barrier per block)
  // measured no better within noise (docs/kernels.md, session 5).
  const bool in_place = gemm_rows_in_place(uk, out_);
  const bool over_m = !in_place && rows > in_;
  const GemmThreadSplit split = gemm_thread_split(uk.mr, uk.nr, rows, in_, out_,
                                                  /*a_prepacked=*/!over_m, /*b_prepacked=*/over_m);
  const OperandSource b{nullptr, 0, pack_transposed_right, &src, /*per_panel=*/true};
  const GemmOutput c{dx.data<float>(), in_};
  if (in_place) {
    gemm_drive_rows(uk, rows, in_, out_, dy.data<float>(), out_, b, c, buf, split);
  } else {
    gemm_drive(uk, rows, in_, out_,
               strided_a(MatrixView::row_major(dy.data<float>(), rows, out_), &sx, uk.transpose), b,
               c, buf, split);
  }
  return Status::ok();
}

}  // namespace grasprt::kernels
