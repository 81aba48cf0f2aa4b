// CPU features, detected once (CPUID) and immutable afterwards. Kernels pick
// their ISA variant from this at start-up; GRASPRT_ISA=avx512|avx2|scalar in
// the environment caps the choice (for tests of every path on one machine).
#pragma once

#include <string>

namespace grasprt {

enum class Isa { kScalar = 0, kAvx2 = 1, kAvx512 = 2 };

struct CpuFeatures {
  bool sse42 = false;
  bool avx2 = false;
  bool fma = false;
  bool avx512f = false;
  bool avx512bw = false;
  bool avx512vl = false;
  bool avx512_bf16 = false;
  bool pclmul = false;
  Isa best = Isa::kScalar;  // widest ISA available and allowed by GRASPRT_ISA
};

const CpuFeatures& cpu_features();
const char* isa_name(Isa isa);
std::string cpu_features_string();

}  // namespace grasprt
