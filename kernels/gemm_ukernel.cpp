#include "kernels/gemm_ukernel.hpp"

#include "kernels/gemm_transpose.hpp"

namespace grasprt::kernels {
namespace {

const GemmUkernel kAvx512Uk{12, 32, f32_gemm_12x32_avx512, "f32_gemm_12x32_avx512",
                            &kTransposeAvx512};
const GemmUkernel kAvx2Uk{6, 16, f32_gemm_6x16_avx2, "f32_gemm_6x16_avx2", &kTransposeAvx2};
const GemmUkernel kScalarUk{4, 8, f32_gemm_4x8_scalar, "f32_gemm_4x8_scalar", &kTransposeScalar};

}  // namespace

Result<const GemmUkernel*> gemm_ukernel_for(KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  switch (p) {
    case KernelPath::kAvx512:
      return &kAvx512Uk;
    case KernelPath::kAvx2:
      return &kAvx2Uk;
    case KernelPath::kScalar:
      return &kScalarUk;
    default:
      break;
  }
  return make_error(ErrorCode::kInvalidArgument, "gemm: the reference path has no microkernel");
}

const GemmUkernel& gemm_ukernel() {
  static const GemmUkernel& chosen = []() -> const GemmUkernel& {
    const Isa best = cpu_features().best;
    if (best == Isa::kAvx512) return kAvx512Uk;
    if (best == Isa::kAvx2) return kAvx2Uk;
    return kScalarUk;
  }();
  return chosen;
}

}  // namespace grasprt::kernels
