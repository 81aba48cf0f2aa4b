// ISA entry points of the softmax kernels (kernels/softmax.hpp).
#pragma once

#include <cstdint>

namespace grasprt::kernels::x86 {
#define GRASPRT_SOFTMAX_DECLS                                                                  \
  void softmax_rows(const float* x, float* y, int64_t r0, int64_t r1, int64_t n, float scale); \
  void softmax_rows_vjp(const float* y, const float* dy, float* dx, int64_t r0, int64_t r1,    \
                        int64_t n, float scale);
namespace avx512 {
GRASPRT_SOFTMAX_DECLS
}
namespace avx2 {
GRASPRT_SOFTMAX_DECLS
}
#undef GRASPRT_SOFTMAX_DECLS
}  // namespace grasprt::kernels::x86
