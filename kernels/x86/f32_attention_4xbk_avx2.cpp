// Tiled online-softmax attention, avx2: attention_body.inc for this ISA
// (4 query rows x 4 vectors of keys per tile).
#include "kernels/x86/simd_avx2.hpp"  // first: see vec_math_avx512.hpp

#include <algorithm>
#include <cmath>
#include <utility>

#include "kernels/x86/attention_x86.hpp"

#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace grasprt::kernels::x86::avx2 {
#include "kernels/x86/attention_body.inc"
}  // namespace grasprt::kernels::x86::avx2
#pragma GCC pop_options
