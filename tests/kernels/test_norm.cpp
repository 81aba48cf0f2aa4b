// Harness cases for kernels/norm.hpp plus argument-error checks.
#include "kernels/x86/vec_math_avx512.hpp"  // first: see there

#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <vector>

#include "engine/cpu_features.hpp"
#include "engine/threads.hpp"
#include "kernels/norm.hpp"
#include "kernels/x86/norm_x86.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;

std::string dims(const Shape& s) {
  std::string l;
  for (int i = 0; i < s.rank(); ++i) l += (i ? "x" : "") + std::to_string(s[i]);
  return l;
}

GRASPRT_OP_CASES(group_norm_cases) {
  struct G {
    Shape x;
    int64_t groups;
  };
  // odd spatial sizes (7x5, 1x1, 1-D, 3-D), channels per group 1..20, the
  // U-Net's 32 groups of 320 channels, and groups of 4800 elements: past
  // the 4096-element statistics chunk, with a partial last chunk.
  const std::vector<G> gs = {{{1, 32, 7, 5}, 8},
                             {{2, 64, 1, 1}, 32},
                             {{1, 320, 8, 8}, 32},
                             {{1, 6, 5}, 3},
                             {{1, 64, 4, 4, 4}, 32},
                             {{1, 40, 3, 17}, 2},
                             {{1, 3, 2, 2}, 3},
                             {{1, 4, 48, 50}, 2},
                             // one channel's span past the statistics chunk
                             // (4900 = 4096 + 804): the VJP's fused sums merge chunks
                             {{1, 2, 70, 70}, 1}};
  std::vector<OpCase> v;
  for (bool silu : {false, true}) {
    // the silu cases keep the seeds they had before the 4800-element case
    uint64_t seed = silu ? 2021 : 2000;
    for (const G& g : gs) {
      OpCase c;
      c.op = "group_norm";
      c.label = dims(g.x) + "_g" + std::to_string(g.groups) + (silu ? "_silu" : "");
      const int64_t ch = g.x[1];
      c.inputs = {case_input(g.x, ++seed, 2.0f), case_input({ch}, ++seed),
                  case_input({ch}, ++seed)};
      // a non-zero mean per channel so the mean subtraction matters
      for (int64_t i = 0; i < c.inputs[0].numel(); ++i) c.inputs[0].data<float>()[i] += 1.5f;
      c.differentiable = {true, false, false};
      c.output_shapes = {g.x};
      c.seed = seed;
      const kernels::GroupNormParams p{g.groups, 1e-5, silu};
      c.attrs = {{"groups", g.groups}, {"eps", p.eps}, {"silu", silu}};
      c.forward = [p](std::span<const Tensor> in, std::span<Tensor> out, KernelPath k) {
        return kernels::group_norm(in[0], in[1], in[2], p, out[0], k);
      };
      c.vjp = [p](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
                  std::span<Tensor> gr, KernelPath k) {
        return kernels::group_norm_vjp(in[0], in[1], in[2], p, cot[0], gr[0], k);
      };
      v.push_back(std::move(c));
    }
  }
  return v;
}

GRASPRT_OP_CASES(layer_norm_cases) {
  std::vector<OpCase> v;
  uint64_t seed = 3000;
  for (const Shape& s :
       std::vector<Shape>{{3, 7}, {1, 17}, {5, 320}, {2, 77, 64}, {4, 16}, {1, 1, 33}}) {
    OpCase c;
    c.op = "layer_norm";
    c.label = dims(s);
    const int64_t ch = s[s.rank() - 1];
    c.inputs = {case_input(s, ++seed, 1.5f), case_input({ch}, ++seed), case_input({ch}, ++seed)};
    c.differentiable = {true, false, false};
    c.output_shapes = {s};
    c.seed = seed;
    c.attrs = {{"eps", 1e-5}};
    c.forward = [](std::span<const Tensor> in, std::span<Tensor> out, KernelPath k) {
      return kernels::layer_norm(in[0], in[1], in[2], 1e-5, out[0], k);
    };
    c.vjp = [](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
               std::span<Tensor> gr, KernelPath k) {
      return kernels::layer_norm_vjp(in[0], in[1], in[2], 1e-5, cot[0], gr[0], k);
    };
    v.push_back(std::move(c));
  }
  return v;
}

// The streaming-store variant (used for outputs >= 16 MiB, too large for a
// harness case) must write exactly what the plain stores write: rows of
// whole vectors (s = 48) and with partial tails (s = 37), outputs 64-byte
// aligned (streamed) and 4 bytes off (the unaligned prologue / plain stores).
using NormRowsFn = void (*)(const float*, float*, const float*, const float*, int64_t, int64_t,
                            int64_t, int64_t, int64_t, float, bool, bool, float*);
using NormRowsVjpFn = void (*)(const float*, const float*, const float*, const float*, float*,
                               int64_t, int64_t, int64_t, int64_t, int64_t, float, bool, bool,
                               const float*);

void expect_streaming_matches(NormRowsFn fwd, NormRowsVjpFn vjp, const char* isa) {
  const int64_t groups = 3, cg = 2, rows = 2 * groups;
  for (int64_t s : {37, 48})
    for (int64_t off : {0, 1})
      for (bool silu : {false, true}) {
        const int64_t n = rows * cg * s;
        Tensor x = case_input({n}, 11, 2.0f), dy = case_input({n}, 12),
               g = case_input({groups * cg}, 13), b = case_input({groups * cg}, 14);
        std::vector<Tensor> o;
        for (int k = 0; k < 4; ++k) o.push_back(case_input({n + 16}, 20 + k));
        auto at = [&](int k) { return o[k].data<float>() + off; };
        const float *xp = x.data<float>(), *gp = g.data<float>(), *bp = b.data<float>();
        fwd(xp, at(0), gp, bp, 0, rows, groups, cg, s, 1e-5f, silu, false, nullptr);
        fwd(xp, at(1), gp, bp, 0, rows, groups, cg, s, 1e-5f, silu, true, nullptr);
        vjp(xp, gp, bp, dy.data<float>(), at(2), 0, rows, groups, cg, s, 1e-5f, silu, false,
            nullptr);
        vjp(xp, gp, bp, dy.data<float>(), at(3), 0, rows, groups, cg, s, 1e-5f, silu, true,
            nullptr);
        const std::string what = std::string(isa) + " s " + std::to_string(s) + " off " +
                                 std::to_string(off) + " silu " + std::to_string(silu);
        EXPECT_EQ(0, std::memcmp(at(0), at(1), n * sizeof(float))) << what;
        EXPECT_EQ(0, std::memcmp(at(2), at(3), n * sizeof(float))) << what;
      }
}

TEST(Norm, StreamingStoresWriteTheSameBits) {
  // paths above the GRASPRT_ISA cap (or the CPU) are not run
  if (cpu_features().best < Isa::kAvx2) GTEST_SKIP() << "ISA capped below AVX2";
  expect_streaming_matches(kernels::x86::avx2::norm_rows, kernels::x86::avx2::norm_rows_vjp,
                           "avx2");
  if (cpu_features().best < Isa::kAvx512) GTEST_SKIP() << "no AVX-512: avx2 path checked only";
  expect_streaming_matches(kernels::x86::avx512::norm_rows, kernels::x86::avx512::norm_rows_vjp,
                           "avx512");
}

// Saved statistics (what the tape keeps): the forward's [mean, rstd] per
// group agree with the reference's; the VJP given them is bit-identical to
// recomputing (GN+SiLU: the same row_stats) or within f32 rounding (plain:
// f32 saved stats vs its fused f64 ones), on every path, including a group
// past the 4096-element chunk and 1-channel groups.
// Groups of >= 512 KiB run the team schedule (both threads on one group at
// a time, chunked statistics merged in order): the forward, its statistics
// and the plain VJP with them are the bits of the one-thread schedule; GN +
// SiLU's VJP is the same with or without saved statistics; all against the
// reference. 4 x 256^2 (s % 4096 == 0: the VJPs too) and 1 x 300^2 x 4
// channels (forward only).
TEST(Norm, TeamScheduleForLargeGroups) {
  if (num_threads() < 2) GTEST_SKIP() << "one thread: no team schedule";
  struct G {
    Shape x;
    int64_t groups;
  };
  for (const G& g : std::vector<G>{{{1, 8, 256, 256}, 2}, {{1, 4, 300, 300}, 1}}) {
    const int64_t c = g.x[1];
    Tensor x = case_input(g.x, 61, 2.0f), dy = case_input(g.x, 62);
    Tensor gamma = case_input({c}, 63), beta = case_input({c}, 64);
    for (const bool silu : {false, true}) {
      const kernels::GroupNormParams p{g.groups, 1e-5, silu};
      auto empty = [&] { return Tensor::empty(g.x, DType::kF32).value(); };
      Tensor y2 = empty(), y1 = empty(), yr = empty(), d2 = empty(), d1 = empty(), dr = empty();
      Tensor d2n = empty();
      Tensor st2 = Tensor::empty({g.groups, 2}, DType::kF32).value();
      Tensor st1 = Tensor::empty({g.groups, 2}, DType::kF32).value();
      const int threads = num_threads();
      ASSERT_TRUE(kernels::group_norm(x, gamma, beta, p, y2, KernelPath::kBest, &st2).is_ok());
      ASSERT_TRUE(
          kernels::group_norm_vjp(x, gamma, beta, p, dy, d2, KernelPath::kBest, &st2).is_ok());
      ASSERT_TRUE(kernels::group_norm_vjp(x, gamma, beta, p, dy, d2n, KernelPath::kBest).is_ok());
      set_num_threads(1);
      ASSERT_TRUE(kernels::group_norm(x, gamma, beta, p, y1, KernelPath::kBest, &st1).is_ok());
      ASSERT_TRUE(
          kernels::group_norm_vjp(x, gamma, beta, p, dy, d1, KernelPath::kBest, &st1).is_ok());
      set_num_threads(threads);
      ASSERT_TRUE(kernels::group_norm(x, gamma, beta, p, yr, KernelPath::kReference).is_ok());
      ASSERT_TRUE(
          kernels::group_norm_vjp(x, gamma, beta, p, dy, dr, KernelPath::kReference).is_ok());
      const std::string what = dims(g.x) + (silu ? " silu" : "");
      EXPECT_EQ(rel_l2_any(y2, y1), 0.0) << what;
      EXPECT_EQ(rel_l2_any(st2, st1), 0.0) << what;
      EXPECT_LE(rel_l2_any(y2, yr), 1e-5) << what;
      EXPECT_LE(rel_l2_any(d2, dr), 1e-5) << what;
      if (silu)
        EXPECT_EQ(rel_l2_any(d2, d2n), 0.0) << what;
      else
        EXPECT_EQ(rel_l2_any(d2, d1), 0.0) << what;
    }
  }
}

TEST(Norm, SavedStatisticsGiveTheSameVjp) {
  struct G {
    Shape x;
    int64_t groups;
  };
  // spans that are whole vector pairs (s % 32 == 0) take the unmasked
  // plain VJP with rows side by side: 4, 2 and 1 at a time (row sizes
  // 10 KiB, 96 KiB, 256 KiB of x + dy), odd row counts per thread
  for (const G& g : std::vector<G>{{{2, 6, 7, 5}, 3},
                                   {{1, 2, 70, 70}, 2},
                                   {{1, 8, 3, 3}, 8},
                                   {{2, 14, 8, 8}, 7},
                                   {{1, 20, 16, 16}, 4},
                                   {{1, 6, 64, 64}, 2},
                                   {{1, 2, 128, 128}, 1}})
    for (bool silu : {false, true})
      for (KernelPath k :
           {KernelPath::kReference, KernelPath::kScalar, KernelPath::kAvx2, KernelPath::kAvx512}) {
        if (!kernels::resolve_path(k).is_ok()) continue;  // above this CPU / GRASPRT_ISA
        const int64_t ch = g.x[1], rows = g.x[0] * g.groups;
        Tensor x = case_input(g.x, 31, 2.0f), dy = case_input(g.x, 32), ga = case_input({ch}, 33),
               be = case_input({ch}, 34);
        for (int64_t i = 0; i < x.numel(); ++i) x.data<float>()[i] += 1.5f;
        Tensor y = Tensor::empty(g.x, DType::kF32).value();
        Tensor st = Tensor::empty({rows, 2}, DType::kF32).value();
        Tensor st_ref = Tensor::empty({rows, 2}, DType::kF32).value();
        const kernels::GroupNormParams p{g.groups, 1e-5, silu};
        ASSERT_TRUE(kernels::group_norm(x, ga, be, p, y, k, &st).is_ok());
        ASSERT_TRUE(kernels::group_norm(x, ga, be, p, y, KernelPath::kReference, &st_ref).is_ok());
        const std::string what = dims(g.x) + " silu " + std::to_string(silu) + " path " +
                                 std::to_string(static_cast<int>(k));
        for (int64_t r = 0; r < 2 * rows; ++r)
          EXPECT_NEAR(st.data<float>()[r], st_ref.data<float>()[r],
                      2e-6 * std::abs(st_ref.data<float>()[r]))
              << what << " stat " << r;
        Tensor dx0 = Tensor::empty(g.x, DType::kF32).value();
        Tensor dx1 = Tensor::empty(g.x, DType::kF32).value();
        ASSERT_TRUE(kernels::group_norm_vjp(x, ga, be, p, dy, dx0, k).is_ok());
        ASSERT_TRUE(kernels::group_norm_vjp(x, ga, be, p, dy, dx1, k, &st).is_ok());
        if (silu || k == KernelPath::kReference || k == KernelPath::kScalar)
          EXPECT_EQ(0, std::memcmp(dx0.raw(), dx1.raw(), x.numel() * sizeof(float))) << what;
        else
          EXPECT_LT(rel_l2(dx1, dx0), 1e-6) << what;
      }
}

// The AVX-512 GN + SiLU math (vec_math_avx512.hpp) over a strided sweep of
// every float bit pattern (1 in 4099: all exponents, both signs, NaN, Inf,
// denormals) plus the specials, against f64: silu_neg_log2e512(t) vs
// silu(-t ln 2) (its own error, without the rounding of t) and
// sigmoid_div512(z) vs sigmoid(z) (with it). Measured: silu 2.5e-7 max
// relative (|silu| >= 1e-30; below, absolute < 1e-36), sigmoid 3.7e-6 at
// z = -68 from the rounding of t, <= 1e-6 for |z| <= 10.
__attribute__((target("avx512f,avx512bw,avx512vl,avx512dq,fma"))) void lean_silu_sigmoid(
    const float* t, const float* z, float* silu, float* sig) {
  _mm512_storeu_ps(silu, kernels::x86::silu_neg_log2e512(_mm512_loadu_ps(t)));
  _mm512_storeu_ps(sig, kernels::x86::sigmoid_div512(_mm512_loadu_ps(z)));
}

TEST(Norm, LeanSiluAndSigmoidAccuracy) {
  if (cpu_features().best < Isa::kAvx512) GTEST_SKIP() << "no AVX-512 (or GRASPRT_ISA cap)";
  std::vector<float> zs = {0.0f,   -0.0f,   INFINITY, -INFINITY, NAN,  -88.0f, -104.0f, 89.0f,
                           1e-30f, -1e-30f, 10.0f,    -10.0f,    0.5f, -0.5f,  127.9f,  -127.9f};
  for (uint64_t b = 0; b < (uint64_t{1} << 32); b += 4099) {
    float v;
    const auto bits = static_cast<uint32_t>(b);
    std::memcpy(&v, &bits, 4);
    zs.push_back(v);
  }
  while (zs.size() % 16) zs.push_back(1.0f);
  double silu_rel = 0, silu_tail = 0, sig_rel = 0, sig_rel10 = 0;
  int64_t mismatches = 0;
  for (size_t i = 0; i < zs.size(); i += 16) {
    float t[16], silu[16], sig[16];
    for (int l = 0; l < 16; ++l) t[l] = zs[i + l] * -1.44269504088896341f;
    lean_silu_sigmoid(t, &zs[i], silu, sig);
    for (int l = 0; l < 16; ++l) {
      const double z = -static_cast<double>(t[l]) * 0.693147180559945309;  // what t encodes
      const double ref = std::isinf(z) ? (z > 0 ? INFINITY : NAN) : z / (1.0 + std::exp(-z));
      const double zz = zs[i + l], sref = 1.0 / (1.0 + std::exp(-zz));
      if (std::isnan(ref) != std::isnan(silu[l]) || std::isnan(sref) != std::isnan(sig[l]) ||
          (std::isinf(ref) && silu[l] != ref)) {
        if (++mismatches < 5)
          ADD_FAILURE() << "z " << zz << ": silu " << silu[l] << " vs " << ref << ", sigmoid "
                        << sig[l] << " vs " << sref;
        continue;
      }
      if (std::isnan(ref) || std::isinf(ref)) continue;
      if (std::abs(ref) >= 1e-30)
        silu_rel = std::max(silu_rel, std::abs(silu[l] - ref) / std::abs(ref));
      else
        silu_tail = std::max(silu_tail, std::abs(silu[l] - ref));
      if (sref >= 1e-30) {
        const double e = std::abs(sig[l] - sref) / sref;
        sig_rel = std::max(sig_rel, e);
        if (std::abs(zz) <= 10) sig_rel10 = std::max(sig_rel10, e);
      } else {
        EXPECT_LT(sig[l], 1e-30) << "z " << zz;
      }
    }
  }
  EXPECT_EQ(mismatches, 0);
  EXPECT_LT(silu_rel, 4e-7);
  EXPECT_LT(silu_tail, 1e-36);
  EXPECT_LT(sig_rel, 5e-6);
  EXPECT_LT(sig_rel10, 1.5e-6);
  // the limits the kernels rely on
  float t[16], z[16], silu[16], sig[16];
  for (int l = 0; l < 16; ++l) {
    z[l] = l < 8 ? -INFINITY : INFINITY;
    t[l] = l < 8 ? INFINITY : -INFINITY;
  }
  lean_silu_sigmoid(t, z, silu, sig);
  EXPECT_TRUE(std::isnan(silu[0]));  // -Inf * sigmoid(-Inf) = -Inf * 0
  EXPECT_EQ(silu[8], INFINITY);
  EXPECT_EQ(sig[0], 0.0f);
  EXPECT_EQ(sig[8], 1.0f);
}

TEST(Norm, RejectsStatisticsOfTheWrongShape) {
  Tensor x = case_input({2, 8, 3, 3}, 1), y = case_input({2, 8, 3, 3}, 2);
  Tensor st = Tensor::empty({4, 2}, DType::kF32).value();  // 2 x 4 groups = 8 rows
  const Status st1 =
      kernels::group_norm(x, Tensor(), Tensor(), {4, 1e-5, false}, y, KernelPath::kBest, &st);
  EXPECT_EQ(st1.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st1.message().find("'stats' has shape [4, 2], expected [8, 2]"), std::string::npos)
      << st1.message();
  const Status st2 = kernels::group_norm_vjp(x, Tensor(), Tensor(), {4, 1e-5, false}, x, y,
                                             KernelPath::kBest, &st);
  EXPECT_EQ(st2.code(), ErrorCode::kShapeMismatch);
}

TEST(Norm, RejectsGroupsThatDoNotDivideChannels) {
  Tensor x = case_input({1, 10, 2, 2}, 1), y = case_input({1, 10, 2, 2}, 2);
  const Status st = kernels::group_norm(x, Tensor(), Tensor(), {3, 1e-5, false}, y);
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("10 channels do not split into 3 groups"), std::string::npos)
      << st.message();
}

TEST(Norm, RejectsWrongGammaShape) {
  Tensor x = case_input({2, 8}, 1), y = case_input({2, 8}, 2), g = case_input({7}, 3);
  const Status st = kernels::layer_norm(x, g, Tensor(), 1e-5, y);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("'gamma' has shape [7], expected [8]"), std::string::npos)
      << st.message();
}

TEST(Norm, WithoutAffineNormalisesToZeroMeanUnitVariance) {
  Tensor x = case_input({1, 4, 8, 8}, 5, 3.0f),
         y = Tensor::empty({1, 4, 8, 8}, DType::kF32).value();
  ASSERT_TRUE(kernels::group_norm(x, Tensor(), Tensor(), {2, 0.0, false}, y).is_ok());
  double s = 0, sq = 0;
  for (int64_t i = 0; i < 128; ++i) {
    s += y.data<float>()[i];
    sq += y.data<float>()[i] * y.data<float>()[i];
  }
  EXPECT_NEAR(s / 128, 0.0, 1e-6);
  EXPECT_NEAR(sq / 128, 1.0, 1e-5);
}

}  // namespace
}  // namespace grasprt::testing
