// Binary element-wise spans, avx2: elementwise_body.inc compiled for this ISA.
#include <algorithm>
#include <cstring>

#include "kernels/x86/elementwise_x86.hpp"
#include "kernels/x86/simd_avx2.hpp"

#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace grasprt::kernels::x86::avx2 {
#include "kernels/x86/elementwise_body.inc"
}  // namespace grasprt::kernels::x86::avx2
#pragma GCC pop_options
