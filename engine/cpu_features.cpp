#include "engine/cpu_features.hpp"

#include <cpuid.h>

#include <cstdlib>
#include <cstring>

namespace grasprt {
namespace {

bool os_saves_zmm() {
  unsigned a, b, c, d;
  if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & bit_OSXSAVE)) return false;
  unsigned lo, hi;
  __asm__("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (lo & 0xe6) == 0xe6;  // XMM, YMM, opmask, ZMM_Hi256, Hi16_ZMM
}

bool os_saves_ymm() {
  unsigned a, b, c, d;
  if (!__get_cpuid(1, &a, &b, &c, &d) || !(c & bit_OSXSAVE)) return false;
  unsigned lo, hi;
  __asm__("xgetbv" : "=a"(lo), "=d"(hi) : "c"(0));
  return (lo & 0x6) == 0x6;
}

CpuFeatures detect() {
  CpuFeatures f;
  unsigned a, b, c, d;
  if (__get_cpuid(1, &a, &b, &c, &d)) {
    f.sse42 = c & bit_SSE4_2;
    f.fma = (c & bit_FMA) && os_saves_ymm();
    f.pclmul = c & bit_PCLMUL;
  }
  if (__get_cpuid_count(7, 0, &a, &b, &c, &d)) {
    f.avx2 = (b & bit_AVX2) && os_saves_ymm();
    const bool zmm = os_saves_zmm();
    f.avx512f = (b & bit_AVX512F) && zmm;
    f.avx512bw = (b & bit_AVX512BW) && zmm;
    f.avx512vl = (b & bit_AVX512VL) && zmm;
  }
  if (__get_cpuid_count(7, 1, &a, &b, &c, &d)) f.avx512_bf16 = (a & (1u << 5)) && f.avx512f;

  Isa best = Isa::kScalar;
  if (f.avx2 && f.fma) best = Isa::kAvx2;
  if (f.avx512f && f.avx512bw && f.avx512vl && f.fma) best = Isa::kAvx512;
  if (const char* cap = std::getenv("GRASPRT_ISA")) {
    Isa want = best;
    if (std::strcmp(cap, "scalar") == 0) want = Isa::kScalar;
    if (std::strcmp(cap, "avx2") == 0) want = Isa::kAvx2;
    if (static_cast<int>(want) < static_cast<int>(best)) best = want;
  }
  f.best = best;
  return f;
}

}  // namespace

const CpuFeatures& cpu_features() {
  static const CpuFeatures features = detect();
  return features;
}

const char* isa_name(Isa isa) {
  switch (isa) {
    case Isa::kScalar:
      return "scalar";
    case Isa::kAvx2:
      return "avx2";
    case Isa::kAvx512:
      return "avx512";
  }
  return "?";
}

std::string cpu_features_string() {
  const CpuFeatures& f = cpu_features();
  std::string s;
  auto add = [&](bool on, const char* n) {
    if (on) s += std::string(s.empty() ? "" : " ") + n;
  };
  add(f.sse42, "sse4.2");
  add(f.pclmul, "pclmul");
  add(f.avx2, "avx2");
  add(f.fma, "fma");
  add(f.avx512f, "avx512f");
  add(f.avx512bw, "avx512bw");
  add(f.avx512vl, "avx512vl");
  add(f.avx512_bf16, "avx512_bf16");
  return s + " -> " + isa_name(f.best);
}

}  // namespace grasprt
