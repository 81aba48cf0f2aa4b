// Binary element-wise spans, avx512: elementwise_body.inc compiled for this ISA.
#include "kernels/x86/simd_avx512.hpp"  // first: see vec_math_avx512.hpp

#include <algorithm>
#include <cstring>

#include "kernels/x86/elementwise_x86.hpp"

#pragma GCC push_options
#pragma GCC target("avx512f,avx512bw,avx512vl,avx512dq,fma")
namespace grasprt::kernels::x86::avx512 {
#include "kernels/x86/elementwise_body.inc"
}  // namespace grasprt::kernels::x86::avx512
#pragma GCC pop_options
