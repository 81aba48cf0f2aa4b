// Tiled online-softmax attention, avx512: attention_body.inc for this ISA
// (4 query rows x 4 vectors of keys per tile).
#include "kernels/x86/simd_avx512.hpp"  // first: see vec_math_avx512.hpp

#include <algorithm>
#include <cmath>
#include <utility>

#include "kernels/x86/attention_x86.hpp"

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,fma")
namespace grasprt::kernels::x86::avx512 {
#include "kernels/x86/attention_body.inc"
}  // namespace grasprt::kernels::x86::avx512
#pragma GCC pop_options
