// ISA entry points of the group/layer-norm kernels (kernels/norm.hpp).
// Rows [r0, r1) of Cg channels x S elements; gamma/beta may be null.
// stream: write y with non-temporal stores (outputs much larger than L2).
// stats: per-row [mean, rstd] at stats + 2 r, written by norm_rows and, when
// not null, read by norm_rows_vjp instead of recomputing them.
#pragma once

#include <cstdint>

namespace grasprt::kernels::x86 {
#define GRASPRT_NORM_DECLS                                                                     \
  void norm_rows(const float* x, float* y, const float* gamma, const float* beta, int64_t r0,  \
                 int64_t r1, int64_t groups, int64_t cg, int64_t s, float eps, bool silu,      \
                 bool stream, float* stats);                                                   \
  void norm_rows_vjp(const float* x, const float* gamma, const float* beta, const float* dy,   \
                     float* dx, int64_t r0, int64_t r1, int64_t groups, int64_t cg, int64_t s, \
                     float eps, bool silu, bool stream, const float* stats);
namespace avx512 {
GRASPRT_NORM_DECLS
}
namespace avx2 {
GRASPRT_NORM_DECLS
}
#undef GRASPRT_NORM_DECLS
}  // namespace grasprt::kernels::x86
