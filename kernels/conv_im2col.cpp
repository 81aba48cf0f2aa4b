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
  const int64_t panels = (xc + w - 1) / w;
  const int64_t ksp = g.kd * g.kh * g.kw;
  for (int64_t kk = 0; kk < kc; ++kk) {
    const int64_t k = k0 + kk;
    const int64_t ci = k / ksp;
    const int64_t r = k % ksp;
    const int64_t a = r / (g.kh * g.kw), b = (r / g.kw) % g.kh, c = r % g.kw;
    const float* plane = src->x + ci * g.in_plane();
    float* row = dst + kk * w;  // lane l of panel q is row[q * kc * w + l]
    OutPos o = decode(x0, g);
    int64_t q = 0;  // position within the block
    while (q < xc) {
      const int64_t run = std::min(g.ow - o.w, xc - q);  // rest of this output row
      const int64_t in_d = o.d * g.sd + a - g.pd;
      const int64_t in_h = o.h * g.sh + b - g.ph;
      const bool row_ok = in_d >= 0 && in_d < g.id && in_h >= 0 && in_h < g.ih;
      const float* line = plane + (in_d * g.ih + in_h) * g.iw;
      int64_t t = 0;
      while (t < run) {
        const int64_t pos = q + t;
        const int64_t lane = pos % w;
        const int64_t seg = std::min<int64_t>(w - lane, run - t);
        float* d = row + (pos / w) * kc * w + lane;
        const int64_t iw0 =
            (o.w + t) * g.sw + c - g.pw;  // input column of the segment's first lane
        if (!row_ok) {
          for (int64_t s = 0; s < seg; ++s) d[s] = 0.0f;
        } else if (g.sw == 1) {
          // Valid lanes s have 0 <= iw0 + s < iw.
          const int64_t lo = std::clamp<int64_t>(-iw0, 0, seg);
          const int64_t hi = std::clamp<int64_t>(g.iw - iw0, lo, seg);
          for (int64_t s = 0; s < lo; ++s) d[s] = 0.0f;
          if (hi > lo)
            std::memcpy(d + lo, line + iw0 + lo, sizeof(float) * static_cast<size_t>(hi - lo));
          for (int64_t s = hi; s < seg; ++s) d[s] = 0.0f;
        } else {
          for (int64_t s = 0; s < seg; ++s) {
            const int64_t iwx = iw0 + s * g.sw;
            d[s] = iwx >= 0 && iwx < g.iw ? line[iwx] : 0.0f;
          }
        }
        t += seg;
      }
      q += run;
      o.w = 0;
      if (++o.h == g.oh) {
        o.h = 0;
        ++o.d;
      }
    }
    for (int64_t pos = xc; pos < panels * w; ++pos) row[(pos / w) * kc * w + pos % w] = 0.0f;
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
