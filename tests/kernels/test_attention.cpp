// Harness cases for kernels/attention.hpp: self/cross, causal, sequence
// lengths around the key block (32 on AVX2, 64 on AVX-512), the guidance
// layers' shapes (256 queries x 77 keys cross, 256 x 256 self, probability
// export), sequences at and past the forward's whole-row threshold (1024
// keys), head dims 8..512 (the small config's 8 / 12 / 16 and one past 16),
// and a long sequence; plus argument errors.
#include <gtest/gtest.h>

#include <cstring>

#include "engine/threads.hpp"
#include "kernels/attention.hpp"
#include "tests/common/op_harness.hpp"

namespace grasprt::testing {
namespace {

using kernels::AttentionParams;
using kernels::KernelPath;

struct A {
  int64_t b, lq, lk, h, dk, dv;
  bool causal, probs;
  const char* label;
};

OpCase attention_case(const A& a, uint64_t seed) {
  OpCase c;
  c.op = "attention";
  c.label = a.label;
  c.inputs = {case_input({a.b, a.lq, a.h * a.dk}, seed),
              case_input({a.b, a.lk, a.h * a.dk}, seed + 1),
              case_input({a.b, a.lk, a.h * a.dv}, seed + 2)};
  c.output_shapes = {{a.b, a.lq, a.h * a.dv}, {a.b, a.h, a.lq}};
  if (a.probs) c.output_shapes.push_back({a.b, a.lq, a.lk});
  c.seed = seed;
  const AttentionParams p{a.h, 0.0, a.causal};
  c.attrs = {{"heads", a.h}, {"scale", 0.0}, {"causal", a.causal}, {"probs", a.probs}};
  const bool probs = a.probs;
  c.forward = [p, probs](std::span<const Tensor> in, std::span<Tensor> out, KernelPath k) {
    return kernels::attention(in[0], in[1], in[2], p, out[0], &out[1], probs ? &out[2] : nullptr,
                              k);
  };
  c.vjp = [p, probs](std::span<const Tensor> in, std::span<const Tensor> out,
                     std::span<const Tensor> cot, std::span<Tensor> g, KernelPath k) {
    return kernels::attention_vjp(in[0], in[1], in[2], out[0], out[1], p, cot[0], cot[1],
                                  probs ? cot[2] : Tensor(), {&g[0], &g[1], &g[2]}, k);
  };
  return c;
}

GRASPRT_OP_CASES(attention_cases) {
  const std::vector<A> as = {
      {1, 7, 7, 2, 8, 8, false, false, "self_7_h2"},
      {1, 7, 7, 2, 8, 8, true, true, "self_7_h2_causal"},
      {2, 13, 5, 3, 5, 7, false, true, "cross_13x5_h3_dv7"},
      {1, 1, 1, 1, 3, 3, false, true, "single_token"},
      {1, 5, 31, 2, 16, 16, false, true, "keys31"},
      {1, 5, 32, 2, 16, 16, false, false, "keys32"},
      {1, 6, 33, 2, 16, 16, false, false, "keys33"},
      {1, 9, 63, 1, 17, 9, false, true, "keys63"},
      {1, 9, 64, 1, 17, 9, false, false, "keys64"},
      {1, 9, 65, 1, 17, 9, true, false, "keys65_causalrect"},
      {1, 66, 66, 2, 24, 24, true, true, "self_66_causal"},
      {1, 256, 77, 8, 40, 40, false, true, "sd_cross_256x77"},
      {1, 256, 256, 8, 40, 40, false, true, "sd_self_256"},
      {1, 1024, 1024, 1, 64, 64, false, false, "long_1024"},
      {1, 64, 64, 1, 512, 512, false, false, "vae_single_head_512"},
      // around the forward's whole-row threshold (1024 keys): at it the exact
      // two-pass softmax (and fused map export), one past it the online path
      {1, 9, 1024, 2, 160, 160, false, true, "keys1024_whole_row_d160"},
      {1, 9, 1025, 2, 40, 40, false, true, "keys1025_online_probs"},
      {1, 70, 1025, 1, 80, 80, true, false, "keys1025_online_causal"},
      // VJP query groups of 64 rows: causal prefixes skipped across groups
      {1, 200, 200, 1, 8, 8, true, true, "self_200_causal_d8"},
      {1, 13, 77, 2, 80, 64, false, true, "cross_13x77_d80"},
      // the small diffusion config (4 heads, d 8 / 12 / 16): the VJP's
      // transposed dK/dV path (head dims <= 16), one past it (dv 17), a single
      // head split over the threads, and a finite-difference case
      {1, 256, 77, 4, 8, 8, false, true, "small_cross_256x77_d8"},
      {1, 64, 64, 4, 12, 12, false, false, "small_self_64_d12"},
      {1, 16, 16, 4, 16, 16, false, false, "small_self_16_d16"},
      {1, 70, 65, 2, 16, 16, true, true, "small_d16_causal_keys65"},
      {1, 70, 65, 2, 16, 17, true, true, "small_threshold_dv17_causal"},
      {1, 100, 33, 1, 12, 12, false, true, "small_single_head_split"},
      {1, 9, 20, 2, 12, 12, true, true, "small_d12_fd"},
      // session 5: with more than 512 KiB of q rows per batch, forward
      // tasks are groups of up to 16 query tiles running every head (two
      // batches, partial last group and tile, fused map; 1024 x 128
      // channels = exactly 512 KiB: one tile per task, 1025: grouped); last
      // key blocks of one live vector (72 = 64 + 8 keys on both ISAs, causal
      // rows reaching it; 129 = 2 x 64 + 1) and of two (81 = 64 + 17)
      {2, 1030, 77, 2, 64, 64, false, true, "grouped_b2_1030x77"},
      {1, 1024, 9, 2, 64, 64, false, false, "q_512KiB_per_tile"},
      {1, 1025, 9, 2, 64, 64, false, false, "q_512KiB_plus_row_grouped"},
      {1, 70, 72, 2, 16, 16, true, true, "tail_keys72_causal"},
      {1, 9, 81, 2, 24, 24, false, true, "tail_keys81"},
      {1, 6, 129, 1, 40, 40, false, false, "tail_keys129"},
      // session 6: forward shares that are whole heads pack their own heads
      // without a barrier (4 heads x 3 tiles on 2 threads); 3 heads x 3 tiles
      // split mid-head keep the shared packing and the barrier (both with the
      // d 8 paired P V and the VJP's two-rows-per-vector dQ)
      {1, 10, 40, 4, 8, 8, false, false, "heads4_own_pack_d8"},
      {1, 10, 40, 3, 8, 8, false, false, "heads3_shared_pack_d8"},
      // session 7: the forward's P V of a half-vector tail (dv = whole
      // vectors + half a vector: 40 / 24 on AVX-512, 12 / 20 on AVX2) two keys
      // per vector; dv one below and above it, around 77 keys, causal
      {1, 21, 76, 2, 40, 39, true, true, "pair_tail_dv39_keys76_causal"},
      {1, 21, 77, 2, 40, 40, true, true, "pair_tail_dv40_keys77_causal"},
      {1, 21, 78, 2, 40, 41, false, true, "pair_tail_dv41_keys78"},
      {1, 9, 77, 2, 20, 20, false, false, "pair_tail_dv20_fd"},
      // session 8: without a causal mask the VJP's first dK / dV update and
      // first dQ update start from zero (no zeroed rows): two VJP chunks of
      // query rows (2048 + 2), partial tiles, causal for contrast
      {1, 2050, 9, 2, 24, 24, false, false, "vjp_fresh_chunks_2050"},
      {1, 2050, 9, 2, 24, 24, true, false, "vjp_zeroed_chunks_2050_causal"},
  };
  std::vector<OpCase> v;
  uint64_t seed = 7000;
  for (const A& a : as) {
    v.push_back(attention_case(a, seed += 10));
    // the small cases carry the finite-difference check
    v.back().finite_diff = a.lq * a.lk * a.h * (a.dk + a.dv) <= 100000;
  }
  return v;
}

TEST(Attention, RejectsChannelsNotDivisibleByHeads) {
  Tensor q = case_input({1, 4, 10}, 1), k = case_input({1, 4, 10}, 2),
         v = case_input({1, 4, 10}, 3), o = case_input({1, 4, 10}, 4);
  const Status st = kernels::attention(q, k, v, {3, 0, false}, o, nullptr, nullptr);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("must be multiples of heads (3)"), std::string::npos) << st.message();
}

TEST(Attention, RejectsKeyValueLengthMismatch) {
  Tensor q = case_input({1, 4, 8}, 1), k = case_input({1, 5, 8}, 2), v = case_input({1, 6, 8}, 3),
         o = case_input({1, 4, 8}, 4);
  EXPECT_EQ(kernels::attention(q, k, v, {2, 0, false}, o, nullptr, nullptr).code(),
            ErrorCode::kShapeMismatch);
}

TEST(Attention, ScratchArenaRunDoesNotAllocateAndMatches) {
  Tensor q = case_input({1, 100, 64}, 1), k = case_input({1, 77, 64}, 2),
         v = case_input({1, 77, 64}, 3);
  Tensor o1 = Tensor::empty({1, 100, 64}, DType::kF32).value(),
         o2 = Tensor::empty({1, 100, 64}, DType::kF32).value();
  const AttentionParams p{2, 0, false};
  ScratchArena arena(kernels::attention_scratch_bytes(q.shape(), k.shape(), v.shape(), p, false));
  ASSERT_TRUE(
      kernels::attention(q, k, v, p, o1, nullptr, nullptr, KernelPath::kBest, &arena).is_ok());
  EXPECT_GT(arena.high_water(), 0u);
  ASSERT_TRUE(
      kernels::attention(q, k, v, p, o2, nullptr, nullptr, KernelPath::kBest, nullptr).is_ok());
  EXPECT_EQ(rel_l2_any(o1, o2), 0.0);
  ScratchArena tiny(64);
  const Status st = kernels::attention(q, k, v, p, o1, nullptr, nullptr, KernelPath::kBest, &tiny);
  const KernelPath best = kernels::resolve_path(KernelPath::kBest).value();
  if (best == KernelPath::kAvx2 || best == KernelPath::kAvx512) {
    EXPECT_EQ(st.code(), ErrorCode::kOutOfMemory);
  }
}

// The small head dims' extra scratch (paired V / K rows, transposed dK / dV)
// is inside attention_scratch_bytes, forward and VJP, with and without the
// exported map, and the arena runs give the allocating runs' results.
TEST(Attention, SmallHeadScratchArenaRunsMatch) {
  struct S {
    int64_t lq, lk, h, d;
  };
  auto f32 = [](const Shape& s) { return Tensor::empty(s, DType::kF32).value(); };
  for (const S& a : {S{40, 77, 4, 8}, S{33, 33, 4, 12}, S{100, 16, 1, 16}, S{9, 20, 2, 3}}) {
    SCOPED_TRACE(::testing::Message() << "lq " << a.lq << " lk " << a.lk << " d " << a.d);
    Tensor q = case_input({1, a.lq, a.h * a.d}, 31), k = case_input({1, a.lk, a.h * a.d}, 32),
           v = case_input({1, a.lk, a.h * a.d}, 33), dout = case_input({1, a.lq, a.h * a.d}, 34),
           dpr = case_input({1, a.lq, a.lk}, 35);
    const AttentionParams p{a.h, 0, false};
    Tensor o[2] = {f32(dout.shape()), f32(dout.shape())},
           l[2] = {f32({1, a.h, a.lq}), f32({1, a.h, a.lq})},
           pr[2] = {f32(dpr.shape()), f32(dpr.shape())};
    Tensor g[2][3];
    for (int w = 0; w < 2; ++w) {
      ScratchArena fa(kernels::attention_scratch_bytes(q.shape(), k.shape(), v.shape(), p, false));
      ASSERT_TRUE(kernels::attention(q, k, v, p, o[w], &l[w], &pr[w], KernelPath::kBest,
                                     w == 1 ? &fa : nullptr)
                      .is_ok());
      g[w][0] = f32(q.shape());
      g[w][1] = f32(k.shape());
      g[w][2] = f32(v.shape());
      ScratchArena ba(kernels::attention_scratch_bytes(q.shape(), k.shape(), v.shape(), p, true));
      ASSERT_TRUE(kernels::attention_vjp(q, k, v, o[w], l[w], p, dout, Tensor(), dpr,
                                         {&g[w][0], &g[w][1], &g[w][2]}, KernelPath::kBest,
                                         w == 1 ? &ba : nullptr)
                      .is_ok());
    }
    EXPECT_EQ(rel_l2_any(o[0], o[1]), 0.0);
    EXPECT_EQ(rel_l2_any(pr[0], pr[1]), 0.0);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(rel_l2_any(g[0][i], g[1][i]), 0.0) << "grad " << i;
  }
}

// The forward's saved per-head probabilities: their head mean is the
// exported map, and the VJP that reads them (no S = q k^T recompute) gives
// the gradients of the VJP that recomputes them, on every fast ISA path.
TEST(Attention, SavedHeadProbabilitiesMatchAndGiveTheSameGradients) {
  struct S {
    int64_t lq, lk, h, dk, dv;
    bool causal;
  };
  const S shapes[] = {{13, 77, 2, 40, 40, false}, {66, 66, 2, 24, 24, true},
                      {70, 200, 1, 8, 16, true},  {5, 1024, 2, 16, 16, false},
                      {40, 77, 4, 8, 8, false},   {64, 64, 4, 12, 12, true}};
  auto f32 = [](const Shape& s) { return Tensor::empty(s, DType::kF32).value(); };
  uint64_t seed = 9100;
  for (const S& a : shapes)
    for (KernelPath path : {KernelPath::kReference, KernelPath::kAvx2, KernelPath::kAvx512}) {
      if (!kernels::resolve_path(path).is_ok()) continue;
      SCOPED_TRACE(::testing::Message()
                   << "lq " << a.lq << " lk " << a.lk << " path " << static_cast<int>(path));
      Tensor q = case_input({1, a.lq, a.h * a.dk}, seed += 10),
             k = case_input({1, a.lk, a.h * a.dk}, seed + 1),
             v = case_input({1, a.lk, a.h * a.dv}, seed + 2),
             dout = case_input({1, a.lq, a.h * a.dv}, seed + 3),
             dprobs = case_input({1, a.lq, a.lk}, seed + 4);
      const AttentionParams p{a.h, 0, a.causal};
      Tensor o = f32({1, a.lq, a.h * a.dv}), o2 = f32({1, a.lq, a.h * a.dv}),
             lse = f32({1, a.h, a.lq}), probs = f32({1, a.lq, a.lk}),
             hp = f32(kernels::attention_saved_probs_shape(q.shape(), k.shape(), p)),
             hp_ref = f32(hp.shape());
      ASSERT_TRUE(kernels::attention(q, k, v, p, o, &lse, &probs, path, nullptr, &hp).is_ok());
      ASSERT_TRUE(kernels::attention(q, k, v, p, o2, nullptr, nullptr, path).is_ok());
      EXPECT_EQ(rel_l2_any(o, o2), 0.0);  // saving P does not change the output
      ASSERT_TRUE(kernels::attention(q, k, v, p, o2, nullptr, nullptr, KernelPath::kReference,
                                     nullptr, &hp_ref)
                      .is_ok());
      EXPECT_LT(rel_l2_any(hp, hp_ref), 1e-5);
      Tensor mean = f32({1, a.lq, a.lk});
      const float* hd = hp.data<float>();
      float* md = mean.data<float>();
      const int64_t per_head = hp.numel() / a.h;  // 64-key blocks: [j / 64][i][j % 64]
      for (int64_t i = 0; i < a.lq; ++i)
        for (int64_t j = 0; j < a.lk; ++j) {
          double acc = 0;
          for (int64_t h = 0; h < a.h; ++h)
            acc += hd[h * per_head + ((j / 64) * a.lq + i) * 64 + j % 64];
          md[i * a.lk + j] = static_cast<float>(acc / static_cast<double>(a.h));
        }
      EXPECT_LT(rel_l2_any(mean, probs), 1e-6);
      Tensor g[2][3];
      for (int w = 0; w < 2; ++w) {
        g[w][0] = f32(q.shape());
        g[w][1] = f32(k.shape());
        g[w][2] = f32(v.shape());
        ASSERT_TRUE(kernels::attention_vjp(q, k, v, o, lse, p, dout, Tensor(), dprobs,
                                           {&g[w][0], &g[w][1], &g[w][2]}, path, nullptr,
                                           w == 1 ? hp : Tensor())
                        .is_ok());
      }
      for (int i = 0; i < 3; ++i) EXPECT_LT(rel_l2_any(g[0][i], g[1][i]), 1e-5) << "grad " << i;
      Tensor again = f32(q.shape());
      ASSERT_TRUE(kernels::attention_vjp(q, k, v, o, lse, p, dout, Tensor(), dprobs,
                                         {&again, nullptr, nullptr}, path, nullptr, hp)
                      .is_ok());
      EXPECT_EQ(rel_l2_any(again, g[1][0]), 0.0);  // deterministic
    }
}

TEST(Attention, SavedHeadProbabilitiesPastTheKeyBoundAreRejected) {
  Tensor q = case_input({1, 3, 8}, 1), k = case_input({1, 1025, 8}, 2),
         v = case_input({1, 1025, 8}, 3), o = case_input({1, 3, 8}, 4),
         hp = case_input({1, 1, 17, 3, 64}, 5), bad = case_input({1, 1, 3, 1025}, 6);
  const KernelPath best = kernels::resolve_path(KernelPath::kBest).value();
  const Status shape =
      kernels::attention(q, k, v, {1, 0, false}, o, nullptr, nullptr, best, nullptr, &bad);
  EXPECT_EQ(shape.code(), ErrorCode::kShapeMismatch) << shape.message();
  if (best != KernelPath::kAvx2 && best != KernelPath::kAvx512) return;
  const Status st =
      kernels::attention(q, k, v, {1, 0, false}, o, nullptr, nullptr, best, nullptr, &hp);
  EXPECT_EQ(st.code(), ErrorCode::kUnsupported);
  EXPECT_NE(st.message().find("need Lk <= 1024 keys, got 1025"), std::string::npos) << st.message();
}

// Session 8: the forward's tasks (query-tile groups, the fused map, heads
// outermost) and the VJP's (batch, head)s compute results that do not depend
// on the task split (every rank's packed copy is the same, the heads of a
// task run in order), so the one-thread run and every 2-thread run give the
// same bits. Grouped (1025 x 64 x 2 heads: past 512 KiB of q rows), fused
// map (256 x 77, 8 heads of d 8 / 40) and heads outermost (64^2 d 40).
TEST(Attention, TwoThreadRunsGiveTheOneThreadBits) {
  if (num_threads() < 2) GTEST_SKIP() << "one thread: no team";
  struct S {
    int64_t lq, lk, h, d;
    bool probs;
  };
  auto f32 = [](const Shape& s) { return Tensor::empty(s, DType::kF32).value(); };
  const int threads = num_threads();
  for (const S& a : {S{1025, 9, 2, 64, false}, S{256, 77, 8, 8, true}, S{130, 77, 8, 40, true},
                     S{64, 64, 8, 40, false}}) {
    SCOPED_TRACE(::testing::Message() << a.lq << "x" << a.lk << " h " << a.h << " d " << a.d);
    Tensor q = case_input({1, a.lq, a.h * a.d}, 41), k = case_input({1, a.lk, a.h * a.d}, 42),
           v = case_input({1, a.lk, a.h * a.d}, 43), dout = case_input({1, a.lq, a.h * a.d}, 44),
           dpr = case_input({1, a.lq, a.lk}, 45);
    const AttentionParams p{a.h, 0, false};
    constexpr int kRuns = 4;  // run 0 on one thread
    Tensor o[kRuns], l[kRuns], pr[kRuns], g[kRuns][3];
    for (int w = 0; w < kRuns; ++w) {
      set_num_threads(w == 0 ? 1 : threads);
      o[w] = f32(dout.shape());
      l[w] = f32({1, a.h, a.lq});
      pr[w] = f32(dpr.shape());
      ASSERT_TRUE(
          kernels::attention(q, k, v, p, o[w], &l[w], a.probs ? &pr[w] : nullptr, KernelPath::kBest)
              .is_ok());
      for (int i = 0; i < 3; ++i) g[w][i] = f32(i == 0 ? q.shape() : k.shape());
      ASSERT_TRUE(kernels::attention_vjp(q, k, v, o[w], l[w], p, dout, Tensor(),
                                         a.probs ? dpr : Tensor(), {&g[w][0], &g[w][1], &g[w][2]},
                                         KernelPath::kBest)
                      .is_ok());
    }
    set_num_threads(threads);
    for (int w = 1; w < kRuns; ++w) {
      EXPECT_EQ(std::memcmp(o[0].raw(), o[w].raw(), o[0].nbytes()), 0) << "out, run " << w;
      EXPECT_EQ(std::memcmp(l[0].raw(), l[w].raw(), l[0].nbytes()), 0) << "lse, run " << w;
      if (a.probs) {
        EXPECT_EQ(std::memcmp(pr[0].raw(), pr[w].raw(), pr[0].nbytes()), 0) << "map, run " << w;
      }
      for (int i = 0; i < 3; ++i)
        EXPECT_EQ(std::memcmp(g[0][i].raw(), g[w][i].raw(), g[0][i].nbytes()), 0)
            << "grad " << i << ", run " << w;
    }
  }
}

}  // namespace
}  // namespace grasprt::testing
