#include "kernels/gemm_driver.hpp"

#include <algorithm>
#include <cstring>

#include "engine/threads.hpp"
#include "kernels/gemm_transpose.hpp"
#include "kernels/gemm_ukernel_rows.hpp"

namespace grasprt::kernels {
namespace {

int64_t round_up(int64_t v, int64_t m) {
  return (v + m - 1) / m * m;
}
size_t align64(size_t b) {
  return (b + 63) / 64 * 64;
}

// Pointer to the packed block (k block starting at k0, panels from x0) of a
// prepacked operand: blocks of kGemmKc depths, each padded_outer x kcb.
const float* prepacked_block(const OperandSource& s, int64_t x0, int64_t k0, int64_t kcb, int w) {
  return s.prepacked + k0 * s.padded_outer + (x0 / w) * kcb * w;
}

}  // namespace

void pack_strided(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                  float* dst) {
  const auto* s = static_cast<const StridedX*>(ctx);
  for (int64_t p = 0; p * w < xc; ++p) {
    float* d = dst + p * kc * w;
    const int64_t xb = x0 + p * w;
    const int n = static_cast<int>(std::min<int64_t>(w, xc - p * w));
    const float* src = s->data + xb * s->x_stride + k0 * s->k_stride;
    if (s->x_stride == 1) {
      for (int64_t k = 0; k < kc; ++k) {
        std::memcpy(d + k * w, src + k * s->k_stride, sizeof(float) * static_cast<size_t>(n));
        for (int i = n; i < w; ++i) d[k * w + i] = 0.0f;
      }
    } else if (s->k_stride == 1 && s->transpose) {
      transpose_region(*s->transpose, src, s->x_stride, n, kc, d, w, w);
    } else if (s->k_stride == 1) {
      // k outer: w sequential read streams, one contiguous w-float write per k
      // (w <= 64: panel widths are MR or NR).
      const float* rows[64];
      for (int i = 0; i < n; ++i) rows[i] = src + i * s->x_stride;
      for (int64_t k = 0; k < kc; ++k) {
        float* dk = d + k * w;
        for (int i = 0; i < n; ++i) dk[i] = rows[i][k];
        for (int i = n; i < w; ++i) dk[i] = 0.0f;
      }
    } else {
      for (int64_t k = 0; k < kc; ++k)
        for (int i = 0; i < w; ++i)
          d[k * w + i] = i < n ? src[i * s->x_stride + k * s->k_stride] : 0.0f;
    }
  }
}

GemmBlocking gemm_blocking(int mr, int nr) {
  return {round_up(240, mr), round_up(1024, nr), kGemmKc};
}

int64_t balanced_block(int64_t total, int64_t max_block, int64_t unit) {
  const int64_t blocks = (total + max_block - 1) / max_block;
  return std::min(max_block, round_up((total + blocks - 1) / blocks, unit));
}

GemmThreadSplit gemm_thread_split(int mr, int nr, int64_t m, int64_t n, int64_t k, bool a_prepacked,
                                  bool b_prepacked) {
  const int64_t tiles_m = (m + mr - 1) / mr;
  const int64_t tiles_n = (n + nr - 1) / nr;
  int threads = num_threads();
  // Below ~0.5 MFLOP the fork/join costs more than it saves.
  if (m * n * k < (int64_t{1} << 18)) threads = 1;
  // When exactly one operand is packed on the fly, split its dimension (if
  // that leaves each thread >= 2 tiles), so no thread packs it twice: linear
  // (B = weights, prepacked) splits rows and does not pack the activations
  // in both threads; conv (A = weights) splits pixels. Otherwise (and for
  // deep-K convs on tiny images, where splitting pixels would make both
  // threads stream all the weights) split the longer side.
  bool over_n = tiles_n >= tiles_m || tiles_n >= 4 * threads;
  if (a_prepacked != b_prepacked) {
    if (!a_prepacked && tiles_m >= 2 * threads) over_n = false;
    if (!b_prepacked && tiles_n >= 2 * threads) over_n = true;
  }
  const int64_t tiles = over_n ? tiles_n : tiles_m;
  if (tiles < threads) threads = static_cast<int>(std::max<int64_t>(tiles, 1));
  return {threads, over_n, tiles};
}

void gemm_fill_bias(int64_t m0, int64_t m1, int64_t n0, int64_t n1, const GemmOutput& c) {
  if (c.accumulate) return;
  for (int64_t i = m0; i < m1; ++i)
    for (int64_t j = n0; j < n1; ++j)
      c.data[i * c.ldc + j] =
          (c.row_bias ? c.row_bias[i] : 0.0f) + (c.col_bias ? c.col_bias[j] : 0.0f);
}

size_t gemm_driver_scratch_bytes(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k,
                                 bool a_packed, bool b_packed, int threads) {
  const GemmBlocking bl = gemm_blocking(uk);
  const int64_t kc = std::min(bl.kc, std::max<int64_t>(k, 1));
  const int64_t mc = std::min(bl.mc, round_up(std::max<int64_t>(m, 1), uk.mr));
  const int64_t nc = std::min(bl.nc, round_up(std::max<int64_t>(n, 1), uk.nr));
  size_t per = 0;
  if (!a_packed) per += align64(sizeof(float) * static_cast<size_t>(mc * kc));
  if (!b_packed) per += align64(sizeof(float) * static_cast<size_t>(nc * kc));
  return per * static_cast<size_t>(std::max(threads, 1));
}

namespace {

// A read in place by `fn` (A(x, k) = data[x * ld + k]) when fn != null.
struct InPlaceA {
  GemmUkernelRowsFn fn = nullptr;
  const float* data = nullptr;
  int64_t ld = 0;
};

void drive_range(const GemmUkernel& uk, int64_t m0, int64_t m1, int64_t n0, int64_t n1, int64_t k,
                 const OperandSource& a, const InPlaceA& ra, const OperandSource& b,
                 const GemmOutput& c, float* a_buf, float* b_buf) {
  if (m0 >= m1 || n0 >= n1) return;
  const GemmBlocking bl = gemm_blocking(uk);
  const int MR = uk.mr, NR = uk.nr;
  if (k == 0) {  // empty reduction: C = bias (or unchanged when accumulating)
    gemm_fill_bias(m0, m1, n0, n1, c);
    return;
  }
  const int64_t nc_max = balanced_block(n1 - n0, bl.nc, NR);
  const int64_t mc_max = balanced_block(m1 - m0, bl.mc, MR);
  // With one A block each B micropanel is used once right after it is
  // packed: pack it then (into the buffer's first panel, which stays in
  // L1) instead of the whole nc x kc block first (a round trip through L2).
  const bool b_per_panel = !b.prepacked && b.per_panel && m1 - m0 <= mc_max;
  for (int64_t jc = n0; jc < n1; jc += nc_max) {
    const int64_t nc = std::min(nc_max, n1 - jc);
    for (int64_t pc = 0; pc < k; pc += bl.kc) {
      const int64_t kc = std::min(bl.kc, k - pc);
      const float* bblk = b_buf;
      if (b.prepacked) {
        bblk = prepacked_block(b, jc, pc, kc, NR);
      } else if (!b_per_panel) {
        b.pack(b.ctx, jc, nc, pc, kc, NR, b_buf);
      }
      for (int64_t ic = m0; ic < m1; ic += mc_max) {
        const int64_t mc = std::min(mc_max, m1 - ic);
        const float* ablk = nullptr;
        if (ra.fn) {
          // read in place by the tiles below
        } else if (a.prepacked) {
          ablk = prepacked_block(a, ic, pc, kc, MR);
        } else {
          a.pack(a.ctx, ic, mc, pc, kc, MR, a_buf);
          ablk = a_buf;
        }
        auto tile = [&](int64_t ir, int64_t jr) {
          const int mr = static_cast<int>(std::min<int64_t>(MR, mc - ir));
          const int nr = static_cast<int>(std::min<int64_t>(NR, nc - jr));
          TileInit init;
          init.accumulate = pc > 0 || c.accumulate;
          if (!init.accumulate) {
            init.row_bias = c.row_bias ? c.row_bias + ic + ir : nullptr;
            init.col_bias = c.col_bias ? c.col_bias + jc + jr : nullptr;
          }
          const float* bp = b_per_panel ? b_buf : bblk + (jr / NR) * kc * NR;
          float* ct = c.data + (ic + ir) * c.ldc + jc + jr;
          if (ra.fn) {
            ra.fn(kc, ra.data + (ic + ir) * ra.ld + pc, ra.ld, bp, ct, c.ldc, mr, nr, init);
          } else {
            uk.fn(kc, ablk + (ir / MR) * kc * MR, bp, ct, c.ldc, mr, nr, init);
          }
        };
        // The B micropanel (kc x NR, 32 KiB) stays in L1 across the A block.
        for (int64_t jr = 0; jr < nc; jr += NR) {
          if (b_per_panel)
            b.pack(b.ctx, jc + jr, std::min<int64_t>(NR, nc - jr), pc, kc, NR, b_buf);
          for (int64_t ir = 0; ir < mc; ir += MR) tile(ir, jr);
        }
      }
    }
  }
}

void drive(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const OperandSource& a,
           const InPlaceA& ra, const OperandSource& b, const GemmOutput& c, std::byte* scratch,
           const GemmThreadSplit& split) {
  const GemmBlocking bl = gemm_blocking(uk);
  const int64_t kc = std::min(bl.kc, std::max<int64_t>(k, 1));
  const int64_t mc = std::min(bl.mc, round_up(std::max<int64_t>(m, 1), uk.mr));
  const int64_t nc = std::min(bl.nc, round_up(std::max<int64_t>(n, 1), uk.nr));
  // The scratch layout of gemm_driver_scratch_bytes(a_packed = a.prepacked),
  // also when A is read in place (its share then goes unused).
  const size_t a_bytes = a.prepacked ? 0 : align64(sizeof(float) * static_cast<size_t>(mc * kc));
  const size_t b_bytes = b.prepacked ? 0 : align64(sizeof(float) * static_cast<size_t>(nc * kc));
  gemm_for_each_thread(
      split, uk.mr, uk.nr, m, n, [&](int64_t t, int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
        std::byte* mine = scratch + static_cast<size_t>(t) * (a_bytes + b_bytes);
        drive_range(uk, m0, m1, n0, n1, k, a, ra, b, c, reinterpret_cast<float*>(mine),
                    reinterpret_cast<float*>(mine + a_bytes));
      });
}

}  // namespace

void gemm_drive_range(const GemmUkernel& uk, int64_t m0, int64_t m1, int64_t n0, int64_t n1,
                      int64_t k, const OperandSource& a, const OperandSource& b,
                      const GemmOutput& c, float* a_buf, float* b_buf) {
  drive_range(uk, m0, m1, n0, n1, k, a, InPlaceA{}, b, c, a_buf, b_buf);
}

GemmUkernelRowsFn gemm_ukernel_rows(const GemmUkernel& uk) {
  return uk.fn == f32_gemm_12x32_avx512 ? f32_gemm_12x32_avx512_rows : nullptr;
}

bool gemm_rows_in_place(const GemmUkernel& uk, int64_t ld) {
  if (gemm_ukernel_rows(uk) == nullptr) return false;
  // L1: 64-byte lines, 64 sets (32 KiB, 8-way) on the AVX-512 parts we run.
  constexpr int64_t kLine = 64, kSets = 64;
  int per_set[kSets] = {};
  for (int i = 0; i < uk.mr; ++i)
    if (++per_set[(i * ld * static_cast<int64_t>(sizeof(float)) / kLine) % kSets] > uk.mr / 2)
      return false;
  return true;
}

void gemm_drive_rows(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const float* a,
                     int64_t lda, const OperandSource& b, const GemmOutput& c, std::byte* scratch,
                     const GemmThreadSplit& split) {
  drive(uk, m, n, k, OperandSource{}, InPlaceA{gemm_ukernel_rows(uk), a, lda}, b, c, scratch,
        split);
}

void gemm_drive(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const OperandSource& a,
                const OperandSource& b, const GemmOutput& c, std::byte* scratch) {
  gemm_drive(
      uk, m, n, k, a, b, c, scratch,
      gemm_thread_split(uk.mr, uk.nr, m, n, k, a.prepacked != nullptr, b.prepacked != nullptr));
}

void gemm_drive(const GemmUkernel& uk, int64_t m, int64_t n, int64_t k, const OperandSource& a,
                const OperandSource& b, const GemmOutput& c, std::byte* scratch,
                const GemmThreadSplit& split) {
  drive(uk, m, n, k, a, InPlaceA{}, b, c, scratch, split);
}

}  // namespace grasprt::kernels
