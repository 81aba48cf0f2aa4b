#include "kernels/gemm.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "engine/threads.hpp"
#include "kernels/gemm_driver.hpp"

namespace grasprt::kernels {
namespace {

Status check_view(const MatrixView& v, const char* what) {
  if (v.rows < 0 || v.cols < 0)
    return make_error(ErrorCode::kInvalidArgument, std::string(what) + ": negative size");
  if (v.data == nullptr && v.rows * v.cols > 0)
    return make_error(ErrorCode::kInvalidArgument, std::string(what) + ": null data");
  return Status::ok();
}

Status check_gemm(int64_t m, int64_t n, int64_t ka, int64_t kb, const GemmOutput& c) {
  if (ka != kb)
    return make_error(
        ErrorCode::kShapeMismatch,
        "gemm: A has " + std::to_string(ka) + " columns but B has " + std::to_string(kb) + " rows");
  if (c.data == nullptr && m * n > 0)
    return make_error(ErrorCode::kInvalidArgument, "gemm: null output");
  if (c.ldc < n)
    return make_error(ErrorCode::kInvalidArgument,
                      "gemm: ldc " + std::to_string(c.ldc) + " < N " + std::to_string(n));
  return Status::ok();
}

// Runs the driver with scratch from `arena`, or a temporary buffer.
Status run_driver(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const OperandSource& a,
                  const OperandSource& b, const GemmOutput& c, ScratchArena* arena) {
  const size_t need = gemm_driver_scratch_bytes(uk, m, n, k, a.prepacked != nullptr,
                                                b.prepacked != nullptr, num_threads());
  AlignedBuffer own;
  GRASPRT_ASSIGN_OR_RETURN(std::byte * p, take_scratch(arena, need, &own, "gemm"));
  gemm_drive(uk, m, n, k, a, b, c, p);
  return Status::ok();
}

}  // namespace

Result<PackedOperand> PackedOperand::pack(const MatrixView& m, Side side, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(check_view(m, "PackedOperand::pack"));
  GRASPRT_ASSIGN_OR_RETURN(const GemmUkernel* ukp, gemm_ukernel_for(path));
  const GemmUkernel& uk = *ukp;
  PackedOperand p;
  p.uk_ = ukp;
  p.side_ = side;
  const int w = side == Side::kLeft ? uk.mr : uk.nr;
  p.outer_ = side == Side::kLeft ? m.rows : m.cols;
  p.depth_ = side == Side::kLeft ? m.cols : m.rows;
  p.padded_outer_ = (p.outer_ + w - 1) / w * w;
  const size_t floats = static_cast<size_t>(p.padded_outer_ * p.depth_);
  GRASPRT_ASSIGN_OR_RETURN(p.buf_,
                           AlignedBuffer::allocate(std::max<size_t>(floats * sizeof(float), 64)));
  StridedX sx = side == Side::kLeft ? StridedX{m.data, m.row_stride, m.col_stride, uk.transpose}
                                    : StridedX{m.data, m.col_stride, m.row_stride, uk.transpose};
  float* dst = reinterpret_cast<float*>(p.buf_.data());
  for (int64_t k0 = 0; k0 < p.depth_; k0 += kGemmKc) {
    const int64_t kcb = std::min(kGemmKc, p.depth_ - k0);
    pack_strided(&sx, 0, p.outer_, k0, kcb, w, dst + k0 * p.padded_outer_);
  }
  return p;
}

size_t gemm_scratch_bytes(int64_t m, int64_t n, int64_t k, bool a_prepacked, bool b_prepacked,
                          KernelPath path) {
  auto uk = gemm_ukernel_for(path);
  if (!uk.is_ok()) return 0;
  return gemm_driver_scratch_bytes(**uk, m, n, k, a_prepacked, b_prepacked, num_threads());
}

Status gemm(const MatrixView& a, const MatrixView& b, const GemmOutput& c, KernelPath path,
            ScratchArena* scratch) {
  GRASPRT_RETURN_IF_ERROR(check_view(a, "gemm A"));
  GRASPRT_RETURN_IF_ERROR(check_view(b, "gemm B"));
  GRASPRT_RETURN_IF_ERROR(check_gemm(a.rows, b.cols, a.cols, b.rows, c));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  if (p == KernelPath::kReference) return gemm_ref(a, b, c);
  GRASPRT_ASSIGN_OR_RETURN(const GemmUkernel* uk, gemm_ukernel_for(p));
  StridedX ha, hb;
  return run_driver(*uk, a.rows, b.cols, a.cols, strided_a(a, &ha, uk->transpose),
                    strided_b(b, &hb, uk->transpose), c, scratch);
}

Status gemm(const PackedOperand& a, const MatrixView& b, const GemmOutput& c,
            ScratchArena* scratch) {
  if (a.side() != PackedOperand::Side::kLeft)
    return make_error(ErrorCode::kInvalidArgument, "gemm: packed A was packed as a right operand");
  GRASPRT_RETURN_IF_ERROR(check_view(b, "gemm B"));
  GRASPRT_RETURN_IF_ERROR(check_gemm(a.outer(), b.cols, a.depth(), b.rows, c));
  StridedX hb;
  return run_driver(a.ukernel(), a.outer(), b.cols, a.depth(), prepacked(a),
                    strided_b(b, &hb, a.ukernel().transpose), c, scratch);
}

Status gemm(const MatrixView& a, const PackedOperand& b, const GemmOutput& c,
            ScratchArena* scratch) {
  if (b.side() != PackedOperand::Side::kRight)
    return make_error(ErrorCode::kInvalidArgument, "gemm: packed B was packed as a left operand");
  GRASPRT_RETURN_IF_ERROR(check_view(a, "gemm A"));
  GRASPRT_RETURN_IF_ERROR(check_gemm(a.rows, b.outer(), a.cols, b.depth(), c));
  StridedX ha;
  return run_driver(b.ukernel(), a.rows, b.outer(), a.cols,
                    strided_a(a, &ha, b.ukernel().transpose), prepacked(b), c, scratch);
}

}  // namespace grasprt::kernels
