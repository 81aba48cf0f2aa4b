// ISA entry points of the activation kernels (kernels/activations.hpp); each
// works on a contiguous range and is called per thread chunk. One body
// (activations_body.inc) compiled per ISA.
#pragma once

#include <cstdint>

#include "kernels/activations.hpp"

namespace grasprt::kernels::x86 {
// f32_geglu*: rows of 2h inputs (value half, then gate half) -> rows of h outputs.
// stream: non-temporal stores for the aligned full vectors of the output
// (outputs far larger than the caches), fenced before returning.
#define GRASPRT_ACTIVATION_DECLS                                                                 \
  void f32_activation(Activation act, const float* x, float* y, int64_t n, bool stream);         \
  void f32_activation_vjp(Activation act, const float* x, const float* dy, float* dx, int64_t n, \
                          bool stream);                                                          \
  void f32_geglu(const float* x, float* y, int64_t rows, int64_t h, bool stream);                \
  void f32_geglu_vjp(const float* x, const float* dy, float* dx, int64_t rows, int64_t h,        \
                     bool stream);
namespace avx512 {
GRASPRT_ACTIVATION_DECLS
}
namespace avx2 {
GRASPRT_ACTIVATION_DECLS
}
#undef GRASPRT_ACTIVATION_DECLS
}  // namespace grasprt::kernels::x86
