#include "kernels/gemm_bf16.hpp"

#include <algorithm>

#include "engine/cpu_features.hpp"
#include "engine/dtype.hpp"
#include "engine/threads.hpp"

namespace grasprt::kernels {
namespace {

int64_t round_up(int64_t v, int64_t m) {
  return (v + m - 1) / m * m;
}
size_t align64(size_t b) {
  return (b + 63) / 64 * 64;
}

}  // namespace

void bf16_pack_pairs_scalar(const float* src, int64_t panels, int64_t kc, int w, uint16_t* dst) {
  const int64_t kp = (kc + 1) / 2;
  for (int64_t p = 0; p < panels; ++p) {
    const float* s = src + p * kc * w;
    uint16_t* d = dst + p * kp * w * 2;
    for (int64_t k = 0; k < kp * 2; ++k)
      for (int i = 0; i < w; ++i)
        d[(k / 2) * w * 2 + i * 2 + (k % 2)] = k < kc ? f32_to_bf16(s[k * w + i]) : uint16_t{0};
  }
}

namespace {

void to_bf16_pairs(const float* src, int64_t panels, int64_t kc, int w, uint16_t* dst) {
  if (bf16_gemm_available()) {
    bf16_pack_pairs_avx512(src, panels, kc, w, dst);
  } else {
    bf16_pack_pairs_scalar(src, panels, kc, w, dst);
  }
}

// Packs X rows [x0, x0 + xc) x depths [k0, k0 + kc) via the f32 PackFn.
void pack_block(const Bf16OperandSource& s, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                float* tmp, uint16_t* dst) {
  s.pack(s.ctx, x0, xc, k0, kc, w, tmp);
  to_bf16_pairs(tmp, (xc + w - 1) / w, kc, w, dst);
}

const uint16_t* prepacked_block(const Bf16OperandSource& s, int64_t x0, int64_t k0, int64_t kc,
                                int w) {
  return s.prepacked + k0 * s.padded_outer + (x0 / w) * round_up(kc, 2) * w;
}

struct Buffers {
  float* tmp;
  uint16_t* a;
  uint16_t* b;
};

// gemm_drive_range's loop nest and blocking with bf16 pair panels: the f32
// PackFn fills `tmp`, which is then rounded into pairs.
void drive_range(int64_t m0, int64_t m1, int64_t n0, int64_t n1, int64_t k,
                 const Bf16OperandSource& a, const Bf16OperandSource& b, const GemmOutput& c,
                 const Buffers& buf) {
  if (m0 >= m1 || n0 >= n1) return;
  constexpr int MR = kBf16Mr, NR = kBf16Nr;
  const GemmBlocking bl = gemm_blocking(MR, NR);
  // A packed per call against a prepacked B (linear): one N block, so each
  // A block is transposed and rounded once instead of once per N block (the
  // B block then streams from L3 per A block, which costs less than the
  // repeated A pack at short K such as 320).
  const int64_t nc_max = b.prepacked && !a.prepacked ? n1 - n0 : balanced_block(n1 - n0, bl.nc, NR);
  const int64_t mc_max = balanced_block(m1 - m0, bl.mc, MR);
  // This thread's C does not stay in L2 (1 MiB here) between K blocks.
  const bool prefetch_c = (m1 - m0) * (n1 - n0) * int64_t{sizeof(float)} > (int64_t{1} << 20);
  for (int64_t jc = n0; jc < n1; jc += nc_max) {
    const int64_t nc = std::min(nc_max, n1 - jc);
    for (int64_t pc = 0; pc < k; pc += bl.kc) {
      const int64_t kc = std::min(bl.kc, k - pc);
      const int64_t kp = (kc + 1) / 2;
      const uint16_t* bblk = b.prepacked ? prepacked_block(b, jc, pc, kc, NR) : buf.b;
      if (!b.prepacked) pack_block(b, jc, nc, pc, kc, NR, buf.tmp, buf.b);
      for (int64_t ic = m0; ic < m1; ic += mc_max) {
        const int64_t mc = std::min(mc_max, m1 - ic);
        const uint16_t* ablk = a.prepacked ? prepacked_block(a, ic, pc, kc, MR) : buf.a;
        if (!a.prepacked) pack_block(a, ic, mc, pc, kc, MR, buf.tmp, buf.a);
        // The B micropanel stays in L1 across the A block.
        for (int64_t jr = 0; jr < nc; jr += NR) {
          const int nr = static_cast<int>(std::min<int64_t>(NR, nc - jr));
          for (int64_t ir = 0; ir < mc; ir += MR) {
            const int mr = static_cast<int>(std::min<int64_t>(MR, mc - ir));
            TileInit init;
            init.prefetch_c = prefetch_c;
            init.accumulate = pc > 0 || c.accumulate;
            if (!init.accumulate) {
              init.row_bias = c.row_bias ? c.row_bias + ic + ir : nullptr;
              init.col_bias = c.col_bias ? c.col_bias + jc + jr : nullptr;
            }
            bf16_gemm_12x32_avx512bf16(kp, ablk + (ir / MR) * kp * MR * 2,
                                       bblk + (jr / NR) * kp * NR * 2,
                                       c.data + (ic + ir) * c.ldc + jc + jr, c.ldc, mr, nr, init);
          }
        }
      }
    }
  }
}

struct Sizes {
  size_t tmp, a, b;
  size_t per_thread() const { return tmp + a + b; }
};
Sizes sizes(int64_t m, int64_t n, int64_t k, bool a_packed, bool b_packed) {
  const GemmBlocking bl = gemm_blocking(kBf16Mr, kBf16Nr);
  const int64_t kc = std::min(bl.kc, std::max<int64_t>(k, 1));
  const int64_t mc = std::min(bl.mc, round_up(std::max<int64_t>(m, 1), kBf16Mr));
  const int64_t nc = std::min(bl.nc, round_up(std::max<int64_t>(n, 1), kBf16Nr));
  const int64_t kc2 = round_up(kc, 2);
  Sizes s{0, 0, 0};
  s.tmp = align64(sizeof(float) *
                  static_cast<size_t>(std::max(a_packed ? 0 : mc, b_packed ? 0 : nc) * kc));
  if (!a_packed) s.a = align64(sizeof(uint16_t) * static_cast<size_t>(mc * kc2));
  if (!b_packed) s.b = align64(sizeof(uint16_t) * static_cast<size_t>(nc * kc2));
  return s;
}

}  // namespace

bool bf16_gemm_available() {
  static const bool ok = cpu_features().avx512_bf16 && cpu_features().best == Isa::kAvx512;
  return ok;
}

Result<Tensor> bf16_rounded(const Tensor& t) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor r, t.clone());
  if (r.dtype() == DType::kF64) {
    double* d = r.data<double>();
    for (int64_t i = 0; i < r.numel(); ++i)
      d[i] = bf16_to_f32(f32_to_bf16(static_cast<float>(d[i])));
  } else if (r.dtype() == DType::kF32) {
    float* d = r.data<float>();
    for (int64_t i = 0; i < r.numel(); ++i) d[i] = bf16_to_f32(f32_to_bf16(d[i]));
  } else {
    return make_error(ErrorCode::kUnsupported, "bf16_rounded: expected an f32 or f64 tensor");
  }
  return r;
}

Result<PackedBf16Operand> PackedBf16Operand::pack(const MatrixView& m, PackedOperand::Side side) {
  PackedBf16Operand p;
  const bool left = side == PackedOperand::Side::kLeft;
  const int w = left ? kBf16Mr : kBf16Nr;
  p.outer_ = left ? m.rows : m.cols;
  p.depth_ = left ? m.cols : m.rows;
  p.padded_outer_ = round_up(p.outer_, w);
  const int64_t kpad = round_up(p.depth_, 2);
  GRASPRT_ASSIGN_OR_RETURN(
      p.buf_, AlignedBuffer::allocate(std::max<size_t>(
                  64, sizeof(uint16_t) * static_cast<size_t>(p.padded_outer_ * kpad))));
  GRASPRT_ASSIGN_OR_RETURN(
      AlignedBuffer tmp, AlignedBuffer::allocate(std::max<size_t>(
                             64, sizeof(float) * static_cast<size_t>(p.padded_outer_ * kGemmKc))));
  StridedX sx = left ? StridedX{m.data, m.row_stride, m.col_stride}
                     : StridedX{m.data, m.col_stride, m.row_stride};
  const Bf16OperandSource src{nullptr, 0, pack_strided, &sx};
  uint16_t* dst = reinterpret_cast<uint16_t*>(p.buf_.data());
  for (int64_t k0 = 0; k0 < p.depth_; k0 += kGemmKc) {
    const int64_t kcb = std::min(kGemmKc, p.depth_ - k0);
    pack_block(src, 0, p.outer_, k0, kcb, w, reinterpret_cast<float*>(tmp.data()),
               dst + k0 * p.padded_outer_);
  }
  return p;
}

size_t gemm_bf16_scratch_bytes(int64_t m, int64_t n, int64_t k, bool a_packed, bool b_packed,
                               int threads) {
  return sizes(m, n, k, a_packed, b_packed).per_thread() *
         static_cast<size_t>(std::max(threads, 1));
}

void gemm_drive_bf16(int64_t m, int64_t n, int64_t k, const Bf16OperandSource& a,
                     const Bf16OperandSource& b, const GemmOutput& c, std::byte* scratch) {
  if (k == 0) {
    gemm_fill_bias(0, m, 0, n, c);
    return;
  }
  const Sizes sz = sizes(m, n, k, a.prepacked != nullptr, b.prepacked != nullptr);
  const GemmThreadSplit split =
      gemm_thread_split(kBf16Mr, kBf16Nr, m, n, k, a.prepacked != nullptr, b.prepacked != nullptr);
  gemm_for_each_thread(split, kBf16Mr, kBf16Nr, m, n,
                       [&](int64_t t, int64_t m0, int64_t m1, int64_t n0, int64_t n1) {
                         std::byte* mine = scratch + static_cast<size_t>(t) * sz.per_thread();
                         const Buffers buf{reinterpret_cast<float*>(mine),
                                           reinterpret_cast<uint16_t*>(mine + sz.tmp),
                                           reinterpret_cast<uint16_t*>(mine + sz.tmp + sz.a)};
                         drive_range(m0, m1, n0, n1, k, a, b, c, buf);
                       });
}

}  // namespace grasprt::kernels
