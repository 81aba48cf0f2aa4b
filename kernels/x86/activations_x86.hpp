// ISA entry points of the activation kernels (kernels/activations.hpp); each
// works on a contiguous range and is called per thread chunk.
#pragma once

#include <cstdint>

#include "kernels/activations.hpp"

namespace grasprt::kernels::x86 {

void f32_activation_avx512(Activation act, const float* x, float* y, int64_t n);
void f32_activation_vjp_avx512(Activation act, const float* x, const float* dy, float* dx,
                               int64_t n);
void f32_activation_avx2(Activation act, const float* x, float* y, int64_t n);
void f32_activation_vjp_avx2(Activation act, const float* x, const float* dy, float* dx, int64_t n);

// rows of 2h inputs -> rows of h outputs.
void f32_geglu_avx512(const float* x, float* y, int64_t rows, int64_t h);
void f32_geglu_vjp_avx512(const float* x, const float* dy, float* dx, int64_t rows, int64_t h);
void f32_geglu_avx2(const float* x, float* y, int64_t rows, int64_t h);
void f32_geglu_vjp_avx2(const float* x, const float* dy, float* dx, int64_t rows, int64_t h);

}  // namespace grasprt::kernels::x86
