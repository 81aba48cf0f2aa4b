#include "kernels/conv.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "engine/threads.hpp"
#include "kernels/conv_geometry.hpp"
#include "kernels/gemm_driver.hpp"
#include "kernels/gemm_transpose.hpp"
#include "kernels/tensor_args.hpp"

namespace grasprt::kernels {
namespace {

constexpr const char* kOp = "conv";
size_t align64(size_t b) {
  return (b + 63) / 64 * 64;
}

// Columns of dcol per VJP block: ~8 MiB of dcol (few fork/joins), whole NR multiples.
int64_t vjp_block(const ConvGeometry& g, int nr) {
  const int64_t cols =
      std::max<int64_t>(nr, (int64_t{1} << 21) / std::max<int64_t>(g.k(), 1) / nr * nr);
  return std::min(cols, g.p());
}

// Takes `need` bytes from the arena, or allocates them into `own`.
Result<std::byte*> scratch_ptr(size_t need, ScratchArena* arena, AlignedBuffer* own) {
  return take_scratch(arena, need, own, kOp);
}

// The VJP's A operand W^T (X(x, co) = W[co][x]) gathered per call from the
// forward's left-operand pack of W [Cout, K] (K blocks of kGemmKc, panels
// of mr output channels), so a pointwise conv keeps no resident W^T.
struct TransposedLeftPack {
  const float* data;
  int64_t padded_out;         // the pack's padded outer (Cout rounded up to mr)
  int64_t depth;              // its K
  int mr;                     // its panel width (the same microkernel, so == w)
  const TransposeKernel* tk;  // the microkernel's ISA's transpose block
};

// Each mr x mr tile of the pack ([x rows][mr output channels], contiguous)
// is transposed in registers into mr consecutive k rows of the A panel; a
// panel whose columns straddle one of the pack's K blocks takes one part
// per block (the last part also writes the zero columns past xc).
void pack_transposed_left(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                          float* dst) {
  const auto* s = static_cast<const TransposedLeftPack*>(ctx);
  const int64_t mr = s->mr;
  for (int64_t p = 0; p * w < xc; ++p) {
    const int64_t n = std::min<int64_t>(w, xc - p * w);
    float* d = dst + p * kc * w;
    for (int64_t i = 0; i < n;) {
      const int64_t x = x0 + p * w + i, kb0 = x / kGemmKc * kGemmKc;
      const int64_t kcb = std::min(kGemmKc, s->depth - kb0);
      const int64_t part = std::min(n - i, kb0 + kcb - x);
      const int64_t cols_out = i + part == n ? w - i : part;
      const float* blk = s->data + kb0 * s->padded_out + (x - kb0) * mr;
      for (int64_t o = k0; o < k0 + kc;) {  // output channel o = q * mr + r
        const int64_t q = o / mr, oe = std::min((q + 1) * mr, k0 + kc);
        transpose_region(*s->tk, blk + q * kcb * mr + (o - q * mr), mr, part, oe - o,
                         d + (o - k0) * w + i, w, cols_out);
        o = oe;
      }
      i += part;
    }
  }
}

size_t forward_scratch(const GemmUkernel& uk, const ConvGeometry& g) {
  return gemm_driver_scratch_bytes(uk, g.cout, g.p(), g.k(), true, false, num_threads());
}
size_t vjp_scratch(const GemmUkernel& uk, const ConvGeometry& g) {
  if (g.pointwise())
    return gemm_driver_scratch_bytes(uk, g.cin, g.p(), g.cout, true, false, num_threads());
  const int64_t pb = vjp_block(g, uk.nr);
  return align64(sizeof(float) * static_cast<size_t>(g.k() * pb)) +
         gemm_driver_scratch_bytes(uk, g.k(), pb, g.cout, true, false, num_threads());
}

}  // namespace

Result<Conv> Conv::create(const Tensor& weight_in, const Tensor& bias, ConvParams params,
                          KernelPath path, bool with_vjp, WeightPrecision precision,
                          VjpWeights vjp_weights) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool ref = p == KernelPath::kReference;
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(weight_in, kOp, "weight", ref));
  Tensor weight = weight_in;
  if (precision == WeightPrecision::kBf16) {
    GRASPRT_ASSIGN_OR_RETURN(weight, bf16_rounded(weight_in));
  }
  if (weight.rank() != 4 && weight.rank() != 5)
    return make_error(ErrorCode::kShapeMismatch,
                      std::string(kOp) + ": weight has shape " + weight.shape().to_string() +
                          ", expected [Cout, Cin, kH, kW] or [Cout, Cin, kD, kH, kW]");
  if (params.stride < 1 || params.padding < 0)
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(kOp) + ": stride " + std::to_string(params.stride) +
                          " must be >= 1 and padding " + std::to_string(params.padding) + " >= 0");
  Conv cv;
  cv.path_ = p;
  cv.spatial_ = weight.rank() - 2;
  cv.params_ = params;
  cv.cout_ = weight.dim(0);
  cv.cin_ = weight.dim(1);
  cv.kd_ = cv.spatial_ == 3 ? weight.dim(2) : 1;
  cv.kh_ = weight.dim(-2);
  cv.kw_ = weight.dim(-1);
  if (cv.cout_ < 1 || cv.cin_ < 1 || cv.kd_ < 1 || cv.kh_ < 1 || cv.kw_ < 1)
    return make_error(
        ErrorCode::kShapeMismatch,
        std::string(kOp) + ": weight has an empty dimension: " + weight.shape().to_string());
  cv.weight_ = weight;
  cv.with_vjp_ = with_vjp;
  if (bias.defined() && (bias.raw() != nullptr || bias.numel() > 0)) {
    GRASPRT_RETURN_IF_ERROR(check_float_tensor(bias, kOp, "bias", ref));
    GRASPRT_RETURN_IF_ERROR(check_same_dtype(weight, bias, kOp, "weight", "bias"));
    GRASPRT_RETURN_IF_ERROR(check_shape(bias, Shape{cv.cout_}, kOp, "bias"));
    cv.bias_ = bias;
  }
  if (!ref) {
    GRASPRT_ASSIGN_OR_RETURN(cv.uk_, gemm_ukernel_for(p));
    const int64_t k = cv.cin_ * cv.kd_ * cv.kh_ * cv.kw_;
    const MatrixView w = MatrixView::row_major(weight.data<float>(), cv.cout_, k);
    cv.use_bf16_ =
        precision == WeightPrecision::kBf16 && p == KernelPath::kAvx512 && bf16_gemm_available();
    const bool pointwise = k == cv.cin_ && params.stride == 1 && params.padding == 0;
    // 2-D convs take the direct kernel for Cin >= 16: with fewer input
    // channels (the VAE's 4-channel conv_in) the im2col GEMM is faster
    // (4 -> 512 @32x32: 0.115 vs 0.152 ms).
    const bool d2 = cv.cin_ >= 16;
    if ((cv.spatial_ == 3 || d2) && p == KernelPath::kAvx512 && !pointwise &&
        Conv3dDirect::supports(cv.kd_, cv.kh_, cv.kw_, params.stride, params.padding)) {
      GRASPRT_ASSIGN_OR_RETURN(
          cv.direct_, Conv3dDirect::create(weight.data<float>(), cv.cout_, cv.cin_, cv.kd_, cv.kh_,
                                           cv.kw_, cv.use_bf16_));
      cv.use_direct_ = true;
      if (with_vjp && params.stride == 2 && cv.spatial_ == 3) {
        GRASPRT_ASSIGN_OR_RETURN(
            cv.vjp_s2_, Conv3dStridedVjp::create(weight.data<float>(), cv.cout_, cv.cin_, cv.kd_,
                                                 cv.kh_, cv.kw_, params.padding));
        cv.vjp_strided_ = true;
      }
    }
    // The GEMM packs only where the forward may run the GEMM: the direct
    // kernel handles every forward it is prepared for (2-D bf16 outputs at
    // most 8 wide too, since session 7: its lane-rows mode in bf16 pairs,
    // 1280 -> 1280 @8x8 3.1-3.3 ms vs the bf16 GEMM's 3.6-3.8).
    if (cv.use_bf16_ && !cv.use_direct_) {
      GRASPRT_ASSIGN_OR_RETURN(cv.w16_, PackedBf16Operand::pack(w, PackedOperand::Side::kLeft));
    }
    if (!cv.use_direct_ && !cv.use_bf16_) {
      GRASPRT_ASSIGN_OR_RETURN(cv.w_, PackedOperand::pack(w, PackedOperand::Side::kLeft, p));
    }
    const int64_t min_k = std::min({cv.spatial_ == 3 ? cv.kd_ : cv.kh_, cv.kh_, cv.kw_});
    // As a conv the VJP has M = Cin rows: with very few input channels (the
    // VAE's 4-channel conv_in) the MR tile is mostly padding and the im2col
    // of dy (Cout*taps deep) dominates, so those use W^T dy + col2im.
    cv.vjp_by_conv_ =
        params.stride == 1 && params.padding <= min_k - 1 && (cv.cin_ >= 16 || k == cv.cin_);
    const bool resident =
        resident_vjp(vjp_weights, sizeof(float) * static_cast<size_t>(k * cv.cout_));
    if (with_vjp && cv.vjp_by_conv_ && cv.use_direct_ && !resident) {
      cv.vjp_direct_ = true;  // reads direct_ (Conv3dDirect::run_flipped): nothing to pack
    } else if (with_vjp && cv.vjp_by_conv_ && k == cv.cin_ && cv.w_.bytes() > 0 && !resident) {
      cv.vjp_from_w_ = true;  // pointwise: W^T gathered from w_ per call, nothing to pack
    } else if (with_vjp && cv.vjp_by_conv_) {
      const int64_t taps = cv.kd_ * cv.kh_ * cv.kw_;
      GRASPRT_ASSIGN_OR_RETURN(
          AlignedBuffer flip,
          AlignedBuffer::allocate(sizeof(float) * static_cast<size_t>(k * cv.cout_)));
      float* f = reinterpret_cast<float*>(flip.data());
      const float* src = weight.data<float>();
      for (int64_t co = 0; co < cv.cout_; ++co)
        for (int64_t ci = 0; ci < cv.cin_; ++ci)
          for (int64_t t = 0; t < taps; ++t)  // reversing the tap index flips every axis
            f[(ci * cv.cout_ + co) * taps + (taps - 1 - t)] = src[(co * cv.cin_ + ci) * taps + t];
      if (cv.use_direct_) {
        GRASPRT_ASSIGN_OR_RETURN(cv.direct_vjp_, Conv3dDirect::create(f, cv.cin_, cv.cout_, cv.kd_,
                                                                      cv.kh_, cv.kw_, false));
        cv.vjp_resident_direct_ = true;
      } else {
        GRASPRT_ASSIGN_OR_RETURN(
            cv.wt_, PackedOperand::pack(MatrixView::row_major(f, cv.cin_, cv.cout_ * taps),
                                        PackedOperand::Side::kLeft, p));
      }
    } else if (with_vjp && !cv.vjp_strided_) {
      GRASPRT_ASSIGN_OR_RETURN(cv.wt_,
                               PackedOperand::pack(w.transposed(), PackedOperand::Side::kLeft, p));
    }
  }
  return cv;
}

Result<Shape> Conv::output_shape(const Shape& in) const {
  if (in.rank() != spatial_ + 2)
    return make_error(ErrorCode::kShapeMismatch, std::string(kOp) + ": input has shape " +
                                                     in.to_string() + ", expected rank " +
                                                     std::to_string(spatial_ + 2));
  if (in[1] != cin_)
    return make_error(ErrorCode::kShapeMismatch,
                      std::string(kOp) + ": input has " + std::to_string(in[1]) +
                          " channels, weight expects " + std::to_string(cin_));
  Shape out = in;
  out[1] = cout_;
  const int64_t ks[3] = {kd_, kh_, kw_};
  for (int i = 0; i < spatial_; ++i) {
    const int64_t k = ks[3 - spatial_ + i];
    const int64_t span = in[2 + i] + 2 * params_.padding - k;
    if (in[2 + i] < 1 || span < 0)
      return make_error(ErrorCode::kInvalidArgument,
                        std::string(kOp) + ": input " + in.to_string() +
                            " is smaller than the kernel (" + std::to_string(k) +
                            ") after padding " + std::to_string(params_.padding));
    out[2 + i] = span / params_.stride + 1;
  }
  return out;
}

namespace {

ConvGeometry geometry(const Shape& in, const Shape& out, int spatial, int64_t cout, int64_t kd,
                      int64_t kh, int64_t kw, ConvParams p) {
  ConvGeometry g{};
  g.cin = in[1];
  g.cout = cout;
  const bool d3 = spatial == 3;
  g.id = d3 ? in[2] : 1;
  g.od = d3 ? out[2] : 1;
  g.ih = in[spatial];
  g.iw = in[spatial + 1];
  g.oh = out[spatial];
  g.ow = out[spatial + 1];
  g.kd = kd;
  g.kh = kh;
  g.kw = kw;
  g.sd = d3 ? p.stride : 1;
  g.sh = g.sw = p.stride;
  g.pd = d3 ? p.padding : 0;
  g.ph = g.pw = p.padding;
  return g;
}

// The stride-1 VJP as a forward conv: input dy (Cout channels, output size),
// output dx (Cin channels, input size), padding k-1-p.
ConvGeometry flipped(const ConvGeometry& g) {
  ConvGeometry f = g;
  f.cin = g.cout;
  f.cout = g.cin;
  f.id = g.od;
  f.ih = g.oh;
  f.iw = g.ow;
  f.od = g.id;
  f.oh = g.ih;
  f.ow = g.iw;
  f.pd = g.kd - 1 - g.pd;
  f.ph = g.kh - 1 - g.ph;
  f.pw = g.kw - 1 - g.pw;
  return f;
}

}  // namespace

bool Conv::runs_direct(const Shape& input) const {
  auto out = output_shape(input);
  return use_direct_ && out.is_ok();
}

size_t Conv::scratch_bytes(const Shape& input) const {
  if (path_ == KernelPath::kReference) return 0;
  auto out = output_shape(input);
  if (!out.is_ok()) return 0;
  const ConvGeometry g = geometry(input, *out, spatial_, cout_, kd_, kh_, kw_, params_);
  size_t fwd = 0;
  if (use_direct_)
    fwd = direct_.scratch_bytes(g);
  else if (use_bf16_)
    fwd = gemm_bf16_scratch_bytes(g.cout, g.p(), g.k(), true, false, num_threads());
  else
    fwd = forward_scratch(*uk_, g);
  size_t vjp = 0;
  if (with_vjp_) {
    const ConvGeometry f = flipped(g);
    if (vjp_strided_)
      vjp = vjp_s2_.scratch_bytes(g);
    else if (vjp_direct_)
      vjp = direct_.flipped_scratch_bytes(f);
    else if (vjp_resident_direct_)
      vjp = direct_vjp_.scratch_bytes(f);
    else if (vjp_from_w_)
      vjp = gemm_driver_scratch_bytes(*uk_, f.cout, f.p(), f.k(), false, false, num_threads());
    else
      vjp = vjp_by_conv_ ? forward_scratch(*uk_, f) : vjp_scratch(*uk_, g);
  }
  // The arena hands out 64-byte multiples.
  return align64(std::max(fwd, vjp));
}

Status Conv::forward(const Tensor& x, Tensor& y, ScratchArena* scratch) const {
  const bool ref = path_ == KernelPath::kReference;
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(x, kOp, "x", ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(y, kOp, "y", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(x, weight_, kOp, "x", "weight"));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(y, weight_, kOp, "y", "weight"));
  GRASPRT_ASSIGN_OR_RETURN(const Shape out, output_shape(x.shape()));
  GRASPRT_RETURN_IF_ERROR(check_shape(y, out, kOp, "y"));
  const ConvGeometry g = geometry(x.shape(), out, spatial_, cout_, kd_, kh_, kw_, params_);
  const int64_t n = x.dim(0);
  const bool has_bias = bias_.defined() && bias_.numel() > 0;
  if (ref) {
    if (x.dtype() == DType::kF64)
      conv_ref<double>(x.data<double>(), weight_.data<double>(),
                       has_bias ? bias_.data<double>() : nullptr, y.data<double>(), n, g);
    else
      conv_ref<float>(x.data<float>(), weight_.data<float>(),
                      has_bias ? bias_.data<float>() : nullptr, y.data<float>(), n, g);
    return Status::ok();
  }
  AlignedBuffer own;
  if (use_direct_) {
    GRASPRT_ASSIGN_OR_RETURN(std::byte * dbuf,
                             scratch_ptr(direct_.scratch_bytes(g), scratch, &own));
    direct_.run(x.data<float>(), has_bias ? bias_.data<float>() : nullptr, y.data<float>(), n, g,
                dbuf);
    return Status::ok();
  }
  if (use_bf16_) {
    const size_t need = gemm_bf16_scratch_bytes(g.cout, g.p(), g.k(), true, false, num_threads());
    GRASPRT_ASSIGN_OR_RETURN(std::byte * buf16, scratch_ptr(need, scratch, &own));
    for (int64_t b = 0; b < n; ++b) {
      const float* xb = x.data<float>() + b * g.cin * g.in_plane();
      Im2colSource src{xb, &g};
      StridedX sx{xb, 1, g.p()};  // X(p, k) = x[k, p] for pointwise convs
      const Bf16OperandSource bsrc = g.pointwise()
                                         ? Bf16OperandSource{nullptr, 0, pack_strided, &sx}
                                         : Bf16OperandSource{nullptr, 0, pack_im2col, &src};
      GemmOutput c{y.data<float>() + b * g.cout * g.p(), g.p()};
      c.row_bias = has_bias ? bias_.data<float>() : nullptr;
      gemm_drive_bf16(g.cout, g.p(), g.k(), Bf16OperandSource{w16_.data(), w16_.padded_outer()},
                      bsrc, c, buf16);
    }
    return Status::ok();
  }
  const GemmUkernel& uk = *uk_;
  GRASPRT_ASSIGN_OR_RETURN(std::byte * buf, scratch_ptr(forward_scratch(uk, g), scratch, &own));
  for (int64_t b = 0; b < n; ++b) {
    const float* xb = x.data<float>() + b * g.cin * g.in_plane();
    float* yb = y.data<float>() + b * g.cout * g.p();
    Im2colSource src{xb, &g};
    StridedX sx;
    const OperandSource bsrc = g.pointwise()
                                   ? strided_b(MatrixView::row_major(xb, g.cin, g.p()), &sx)
                                   : OperandSource{nullptr, 0, pack_im2col, &src};
    GemmOutput c{yb, g.p()};
    c.row_bias = has_bias ? bias_.data<float>() : nullptr;
    gemm_drive(uk, g.cout, g.p(), g.k(), prepacked(w_), bsrc, c, buf);
  }
  return Status::ok();
}

Status Conv::vjp_input(const Tensor& dy, Tensor& dx, ScratchArena* scratch) const {
  const bool ref = path_ == KernelPath::kReference;
  if (!ref && !with_vjp_)
    return make_error(ErrorCode::kInvalidArgument,
                      "conv: vjp_input needs create(..., with_vjp = true)");
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(dy, kOp, "dy", ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(dx, kOp, "dx", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(dy, weight_, kOp, "dy", "weight"));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(dx, weight_, kOp, "dx", "weight"));
  GRASPRT_ASSIGN_OR_RETURN(const Shape out, output_shape(dx.shape()));
  GRASPRT_RETURN_IF_ERROR(check_shape(dy, out, kOp, "dy"));
  const ConvGeometry g = geometry(dx.shape(), out, spatial_, cout_, kd_, kh_, kw_, params_);
  const int64_t n = dx.dim(0);
  if (ref) {
    if (dy.dtype() == DType::kF64)
      conv_vjp_ref<double>(dy.data<double>(), weight_.data<double>(), dx.data<double>(), n, g);
    else
      conv_vjp_ref<float>(dy.data<float>(), weight_.data<float>(), dx.data<float>(), n, g);
    return Status::ok();
  }
  const GemmUkernel& uk = *uk_;
  AlignedBuffer own;
  if (vjp_strided_) {
    GRASPRT_ASSIGN_OR_RETURN(std::byte * sbuf,
                             scratch_ptr(vjp_s2_.scratch_bytes(g), scratch, &own));
    vjp_s2_.run(dy.data<float>(), dx.data<float>(), n, g, sbuf);
    return Status::ok();
  }
  if (vjp_direct_) {
    const ConvGeometry f = flipped(g);
    GRASPRT_ASSIGN_OR_RETURN(std::byte * vbuf,
                             scratch_ptr(direct_.flipped_scratch_bytes(f), scratch, &own));
    direct_.run_flipped(dy.data<float>(), dx.data<float>(), n, f, vbuf);
    return Status::ok();
  }
  if (vjp_resident_direct_) {
    const ConvGeometry f = flipped(g);
    GRASPRT_ASSIGN_OR_RETURN(std::byte * rbuf,
                             scratch_ptr(direct_vjp_.scratch_bytes(f), scratch, &own));
    direct_vjp_.run(dy.data<float>(), nullptr, dx.data<float>(), n, f, rbuf);
    return Status::ok();
  }
  if (vjp_from_w_) {  // pointwise: dx = W^T dy with W^T gathered from w_
    const ConvGeometry f = flipped(g);
    GRASPRT_ASSIGN_OR_RETURN(std::byte * pbuf,
                             scratch_ptr(gemm_driver_scratch_bytes(uk, f.cout, f.p(), f.k(), false,
                                                                   false, num_threads()),
                                         scratch, &own));
    const TransposedLeftPack wsrc{w_.data(), w_.padded_outer(), cin_, uk.mr, uk.transpose};
    // Threads split dx's rows (input channels) so that no two gather all of W^T.
    const GemmThreadSplit split =
        gemm_thread_split(uk.mr, uk.nr, f.cout, f.p(), f.k(), false, true);
    for (int64_t b = 0; b < n; ++b) {
      const float* dyb = dy.data<float>() + b * f.cin * f.p();
      StridedX sx;
      gemm_drive(uk, f.cout, f.p(), f.k(), OperandSource{nullptr, 0, pack_transposed_left, &wsrc},
                 strided_b(MatrixView::row_major(dyb, f.cin, f.p()), &sx),
                 GemmOutput{dx.data<float>() + b * f.cout * f.p(), f.p()}, pbuf, split);
    }
    return Status::ok();
  }
  if (vjp_by_conv_) {
    const ConvGeometry f = flipped(g);
    GRASPRT_ASSIGN_OR_RETURN(std::byte * fbuf, scratch_ptr(forward_scratch(uk, f), scratch, &own));
    for (int64_t b = 0; b < n; ++b) {
      const float* dyb = dy.data<float>() + b * f.cin * f.in_plane();
      Im2colSource src{dyb, &f};
      StridedX sx;
      const OperandSource bsrc = f.pointwise()
                                     ? strided_b(MatrixView::row_major(dyb, f.cin, f.p()), &sx)
                                     : OperandSource{nullptr, 0, pack_im2col, &src};
      gemm_drive(uk, f.cout, f.p(), f.k(), prepacked(wt_), bsrc,
                 GemmOutput{dx.data<float>() + b * f.cout * f.p(), f.p()}, fbuf);
    }
    return Status::ok();
  }
  GRASPRT_ASSIGN_OR_RETURN(std::byte * buf, scratch_ptr(vjp_scratch(uk, g), scratch, &own));
  for (int64_t b = 0; b < n; ++b) {
    const float* dyb = dy.data<float>() + b * g.cout * g.p();
    float* dxb = dx.data<float>() + b * g.cin * g.in_plane();
    StridedX sx;
    std::memset(dxb, 0, sizeof(float) * static_cast<size_t>(g.cin * g.in_plane()));
    const int64_t pb = vjp_block(g, uk.nr);
    float* dcol = reinterpret_cast<float*>(buf);
    std::byte* gemm_buf = buf + align64(sizeof(float) * static_cast<size_t>(g.k() * pb));
    for (int64_t p0 = 0; p0 < g.p(); p0 += pb) {
      const int64_t pc = std::min(pb, g.p() - p0);
      const MatrixView dyv{dyb + p0, g.cout, pc, g.p(), 1};
      gemm_drive(uk, g.k(), pc, g.cout, prepacked(wt_), strided_b(dyv, &sx), GemmOutput{dcol, pc},
                 gemm_buf);
      parallel_for(g.cin,
                   [&](int64_t c0, int64_t c1) { col2im_add(dcol, p0, pc, g, c0, c1, dxb); });
    }
  }
  return Status::ok();
}

}  // namespace grasprt::kernels
