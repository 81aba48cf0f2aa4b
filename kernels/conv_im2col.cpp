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
  const int64_t panel_stride = kc * w;
  const OutPos first = decode(x0, g);
  // Tap indices of depth k0, advanced incrementally (no divisions per row).
  int64_t ci = k0 / ksp;
  int64_t r = k0 % ksp;
  int64_t ta = r / (g.kh * g.kw), tb = (r / g.kw) % g.kh, tc = r % g.kw;
  for (int64_t kk = 0; kk < kc; ++kk) {
    const float* plane = src->x + ci * g.in_plane();
    float* row = dst + kk * w;  // lane l of panel q is row[q * kc * w + l]
    OutPos o = first;
    int64_t q = 0;      // position within the block
    int64_t panel = 0;  // q / w and q % w, tracked incrementally
    int64_t lane = 0;
    while (q < xc) {
      const int64_t run = std::min(g.ow - o.w, xc - q);  // rest of this output row
      const int64_t in_d = o.d * g.sd + ta - g.pd;
      const int64_t in_h = o.h * g.sh + tb - g.ph;
      const bool row_ok = in_d >= 0 && in_d < g.id && in_h >= 0 && in_h < g.ih;
      const float* line = plane + (in_d * g.ih + in_h) * g.iw;
      int64_t t = 0;
      while (t < run) {
        const int64_t seg = std::min<int64_t>(w - lane, run - t);
        float* d = row + panel * panel_stride + lane;
        const int64_t iw0 =
            (o.w + t) * g.sw + tc - g.pw;  // input column of the segment's first lane
        if (!row_ok) {
          for (int64_t s = 0; s < seg; ++s) d[s] = 0.0f;
        } else if (g.sw == 1) {
          // Valid lanes s have 0 <= iw0 + s < iw.
          const int64_t lo = std::clamp<int64_t>(-iw0, 0, seg);
          const int64_t hi = std::clamp<int64_t>(g.iw - iw0, lo, seg);
          const float* l = line + iw0;
          for (int64_t s = 0; s < lo; ++s) d[s] = 0.0f;
          for (int64_t s = lo; s < hi; ++s) d[s] = l[s];
          for (int64_t s = hi; s < seg; ++s) d[s] = 0.0f;
        } else {
          for (int64_t s = 0; s < seg; ++s) {
            const int64_t iwx = iw0 + s * g.sw;
            d[s] = iwx >= 0 && iwx < g.iw ? line[iwx] : 0.0f;
          }
        }
        t += seg;
        lane += seg;
        if (lane == w) {
          lane = 0;
          ++panel;
        }
      }
      q += run;
      o.w = 0;
      if (++o.h == g.oh) {
        o.h = 0;
        ++o.d;
      }
    }
    if (lane != 0)
      for (int64_t l = lane; l < w; ++l) row[panel * panel_stride + l] = 0.0f;
    if (++tc == g.kw) {
      tc = 0;
      if (++tb == g.kh) {
        tb = 0;
        if (++ta == g.kd) {
          ta = 0;
          ++ci;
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
