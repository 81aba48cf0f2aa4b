// Activations, avx2: activations_body.inc compiled for this ISA.
#include <algorithm>

#include "kernels/x86/activations_x86.hpp"
#include "kernels/x86/simd_avx2.hpp"

#pragma GCC push_options
#pragma GCC target("avx2,fma")
namespace grasprt::kernels::x86::avx2 {
#include "kernels/x86/activations_body.inc"
}  // namespace grasprt::kernels::x86::avx2
#pragma GCC pop_options
