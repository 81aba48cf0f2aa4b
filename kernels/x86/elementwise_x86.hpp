// ISA entry points of the binary element-wise kernels (kernels/elementwise.hpp):
// one row span of the broadcast plan per call; one body
// (elementwise_body.inc) compiled per ISA.
#pragma once

#include <cstdint>

#include "kernels/elementwise.hpp"

namespace grasprt::kernels::x86 {
// f32_binary_span: y[i] = a[i * sa] op b[i * sb], i < n, strides 0 or 1.
// f32_copy: dst = src (n floats). stream: non-temporal stores for the
// aligned full vectors (outputs far larger than the caches), fenced before
// returning; f32_binary_span streams only where one operand is broadcast
// (measured: see elementwise_body.inc). f32_sum: sum of n floats, 4 vector accumulators in a fixed
// order. f32_copy_sum: f32_copy and f32_sum of src in one pass (f32_sum's
// bits).
#define GRASPRT_ELEMENTWISE_DECLS                                                           \
  void f32_binary_span(BinaryOp op, const float* a, int64_t sa, const float* b, int64_t sb, \
                       float* y, int64_t n, bool stream);                                   \
  void f32_copy(const float* src, float* dst, int64_t n, bool stream);                      \
  float f32_sum(const float* p, int64_t n);                                                 \
  float f32_copy_sum(const float* src, float* dst, int64_t n, bool stream);
namespace avx512 {
GRASPRT_ELEMENTWISE_DECLS
}
namespace avx2 {
GRASPRT_ELEMENTWISE_DECLS
}
#undef GRASPRT_ELEMENTWISE_DECLS
}  // namespace grasprt::kernels::x86
