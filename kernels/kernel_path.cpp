#include "kernels/kernel_path.hpp"

#include <cstdlib>
#include <cstring>
#include <string>

namespace grasprt::kernels {

const char* kernel_path_name(KernelPath path) {
  switch (path) {
    case KernelPath::kBest:
      return "best";
    case KernelPath::kReference:
      return "reference";
    case KernelPath::kScalar:
      return "scalar";
    case KernelPath::kAvx2:
      return "avx2";
    case KernelPath::kAvx512:
      return "avx512";
  }
  return "?";
}

bool reference_forced() {
  static const bool forced = [] {
    const char* v = std::getenv("GRASPRT_REFERENCE");
    return v != nullptr && std::strcmp(v, "1") == 0;
  }();
  return forced;
}

Result<KernelPath> resolve_path(KernelPath requested) {
  const Isa best = cpu_features().best;
  switch (requested) {
    case KernelPath::kBest:
      if (reference_forced()) return KernelPath::kReference;
      if (best == Isa::kAvx512) return KernelPath::kAvx512;
      if (best == Isa::kAvx2) return KernelPath::kAvx2;
      return KernelPath::kScalar;
    case KernelPath::kReference:
    case KernelPath::kScalar:
      return requested;
    case KernelPath::kAvx2:
      if (static_cast<int>(best) >= static_cast<int>(Isa::kAvx2)) return requested;
      break;
    case KernelPath::kAvx512:
      if (best == Isa::kAvx512) return requested;
      break;
  }
  return make_error(ErrorCode::kUnsupported,
                    std::string("kernel path '") + kernel_path_name(requested) +
                        "' is not available on this CPU (best ISA: " + isa_name(best) + ")");
}

int available_fast_paths(KernelPath out[3]) {
  int n = 0;
  out[n++] = KernelPath::kScalar;
  const Isa best = cpu_features().best;
  if (static_cast<int>(best) >= static_cast<int>(Isa::kAvx2)) out[n++] = KernelPath::kAvx2;
  if (best == Isa::kAvx512) out[n++] = KernelPath::kAvx512;
  return n;
}

}  // namespace grasprt::kernels
