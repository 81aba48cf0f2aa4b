// Implicit im2col: gathers GEMM panels of the im2col matrix straight from an
// NCDHW image, and the reverse scatter-add for the input VJP.
#include <algorithm>
#include <cstring>

#include "kernels/conv_geometry.hpp"

namespace grasprt::kernels {
namespace {

// Output position p -> (od, oh, ow).
struct OutPos {
  int64_t d, h, w;
};
OutPos decode(int64_t p, const ConvGeometry& g) {
  const int64_t w = p % g.ow;
  const int64_t t = p / g.ow;
  return {t / g.oh, t % g.oh, w};
}

}  // namespace

void pack_im2col(const void* ctx, int64_t x0, int64_t xc, int64_t k0, int64_t kc, int w,
                 float* dst) {
  const auto* src = static_cast<const Im2colSource*>(ctx);
  const ConvGeometry& g = *src->g;
  const int64_t ksp = g.kd * g.kh * g.kw;
  // Groups of kGroup panels, depth by depth: walking every panel of the
  // block per depth strode kc * w floats (32 KiB, a power of two) between
  // stores, which kept hitting the same L1/L2 sets (its stores were ~30 % of
  // the gather), while a single panel at a time reads each depth's 32-float
  // row segment from a different channel plane (planes of 2^k bytes alias
  // in L2). A group reads kGroup * w contiguous floats per depth and writes
  // kGroup short sequential streams.
  constexpr int64_t kGroup = 4;
  struct Tap {
    const float* plane;
    int64_t a, b, c;
  };
  constexpr int64_t kChunk = 256;
  Tap taps[kChunk];
  for (int64_t kb = 0; kb < kc; kb += kChunk) {
    const int64_t kn = std::min(kChunk, kc - kb);
    for (int64_t i = 0; i < kn; ++i) {
      const int64_t k = k0 + kb + i;
      const int64_t r = k % ksp;
      taps[i] = {src->x + (k / ksp) * g.in_plane(), r / (g.kh * g.kw), (r / g.kw) % g.kh, r % g.kw};
    }
    for (int64_t g0 = 0; g0 < xc; g0 += kGroup * w) {
      const int64_t groups = std::min<int64_t>(kGroup, (xc - g0 + w - 1) / w);
      OutPos starts[kGroup];
      for (int64_t q = 0; q < groups; ++q) starts[q] = decode(x0 + g0 + q * w, g);
      for (int64_t i = 0; i < kn; ++i) {
        const Tap& t = taps[i];
        for (int64_t q = 0; q < groups; ++q) {
          const int64_t p0 = g0 + q * w;
          const int64_t pn = std::min<int64_t>(w, xc - p0);
          float* d = dst + (p0 / w) * kc * w + (kb + i) * w;
          OutPos o = starts[q];
          int64_t lane = 0;
          while (lane < pn) {
            const int64_t seg = std::min(g.ow - o.w, pn - lane);  // rest of this output row
            const int64_t in_d = o.d * g.sd + t.a - g.pd;
            const int64_t in_h = o.h * g.sh + t.b - g.ph;
            float* ds = d + lane;
            if (in_d < 0 || in_d >= g.id || in_h < 0 || in_h >= g.ih) {
              for (int64_t s = 0; s < seg; ++s) ds[s] = 0.0f;
            } else {
              const float* line = t.plane + (in_d * g.ih + in_h) * g.iw;
              const int64_t iw0 = o.w * g.sw + t.c - g.pw;  // input column of lane 0
              if (g.sw == 1) {
                // Valid lanes s have 0 <= iw0 + s < iw.
                const int64_t lo = std::clamp<int64_t>(-iw0, 0, seg);
                const int64_t hi = std::clamp<int64_t>(g.iw - iw0, lo, seg);
                for (int64_t s = 0; s < lo; ++s) ds[s] = 0.0f;
                if (hi > lo)
                  std::memcpy(ds + lo, line + iw0 + lo,
                              sizeof(float) * static_cast<size_t>(hi - lo));
                for (int64_t s = hi; s < seg; ++s) ds[s] = 0.0f;
              } else {
                for (int64_t s = 0; s < seg; ++s) {
                  const int64_t iwx = iw0 + s * g.sw;
                  ds[s] = iwx >= 0 && iwx < g.iw ? line[iwx] : 0.0f;
                }
              }
            }
            lane += seg;
            o.w = 0;
            if (++o.h == g.oh) {
              o.h = 0;
              ++o.d;
            }
          }
          for (int64_t l = pn; l < w; ++l) d[l] = 0.0f;
        }
      }
    }
  }
}

void col2im_add(const float* dcol, int64_t p0, int64_t pc, const ConvGeometry& g, int64_t c0,
                int64_t c1, float* dx) {
  const int64_t ksp = g.kd * g.kh * g.kw;
  for (int64_t ci = c0; ci < c1; ++ci) {
    float* plane = dx + ci * g.in_plane();
    for (int64_t r = 0; r < ksp; ++r) {
      const int64_t a = r / (g.kh * g.kw), b = (r / g.kw) % g.kh, c = r % g.kw;
      const float* src = dcol + (ci * ksp + r) * pc;
      OutPos o = decode(p0, g);
      int64_t q = 0;
      while (q < pc) {
        const int64_t run = std::min(g.ow - o.w, pc - q);
        const int64_t in_d = o.d * g.sd + a - g.pd;
        const int64_t in_h = o.h * g.sh + b - g.ph;
        if (in_d >= 0 && in_d < g.id && in_h >= 0 && in_h < g.ih) {
          float* line = plane + (in_d * g.ih + in_h) * g.iw;
          for (int64_t t = 0; t < run; ++t) {
            const int64_t iwx = (o.w + t) * g.sw + c - g.pw;
            if (iwx >= 0 && iwx < g.iw) line[iwx] += src[q + t];
          }
        }
        q += run;
        o.w = 0;
        if (++o.h == g.oh) {
          o.h = 0;
          ++o.d;
        }
      }
    }
  }
}

}  // namespace grasprt::kernels
