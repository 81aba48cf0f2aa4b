#include "kernels/conv3d_direct_vjp.hpp"

#include <algorithm>
#include <cstring>
#include <vector>

#include "engine/threads.hpp"

namespace grasprt::kernels {
namespace {

// Indices x in [0, n) with x % 2 == r.
int64_t parity_count(int64_t n, int r) {
  return (n - r + 1) / 2;
}

}  // namespace

Conv3dStridedVjp::AxisPhase Conv3dStridedVjp::axis_phase(int64_t k, int padding, int r) {
  // dx index x = 2j + r reads dy[j + e] with e = (r + p - c) / 2 for the taps c
  // of matching parity; e grows by 1 as c falls by 2, so the sub-kernel is
  // those taps in descending c, with padding -e_min.
  AxisPhase a;
  for (int64_t c = k - 1; c >= 0; --c)
    if (((r + padding - c) & 1) == 0) a.taps[a.len++] = c;
  if (a.len > 0) a.pad = -(r + padding - a.taps[0]) / 2;
  return a;
}

Result<Conv3dStridedVjp> Conv3dStridedVjp::create(const float* w, int64_t cout, int64_t cin,
                                                  int64_t kd, int64_t kh, int64_t kw, int padding) {
  Conv3dStridedVjp v;
  v.cin_ = cin;
  v.cout_ = cout;
  const int64_t ks[3] = {kd, kh, kw};
  for (int ax = 0; ax < 3; ++ax)
    for (int r = 0; r < 2; ++r) v.axis_[ax][r] = axis_phase(ks[ax], padding, r);
  std::vector<float> sub;
  for (int q = 0; q < 8; ++q) {
    const AxisPhase& z = v.axis_[0][q >> 2];
    const AxisPhase& y = v.axis_[1][(q >> 1) & 1];
    const AxisPhase& x = v.axis_[2][q & 1];
    if (z.len == 0 || y.len == 0 || x.len == 0) continue;
    // Sub-kernel as a forward conv over dy: [Cin][Cout][z.len][y.len][x.len].
    sub.assign(static_cast<size_t>(cin * cout * z.len * y.len * x.len), 0.0f);
    size_t i = 0;
    for (int64_t ci = 0; ci < cin; ++ci)
      for (int64_t co = 0; co < cout; ++co)
        for (int64_t a = 0; a < z.len; ++a)
          for (int64_t b = 0; b < y.len; ++b)
            for (int64_t c = 0; c < x.len; ++c)
              sub[i++] = w[(((co * cin + ci) * kd + z.taps[a]) * kh + y.taps[b]) * kw + x.taps[c]];
    GRASPRT_ASSIGN_OR_RETURN(
        v.phase_[q], Conv3dDirect::create(sub.data(), cin, cout, z.len, y.len, x.len, false));
  }
  return v;
}

ConvGeometry Conv3dStridedVjp::phase_geometry(const ConvGeometry& g, int q) const {
  const int rz = q >> 2, ry = (q >> 1) & 1, rx = q & 1;
  const AxisPhase &z = axis_[0][rz], &y = axis_[1][ry], &x = axis_[2][rx];
  ConvGeometry f{};
  f.cin = g.cout;
  f.cout = g.cin;
  f.id = g.od;
  f.ih = g.oh;
  f.iw = g.ow;
  f.od = parity_count(g.id, rz);
  f.oh = parity_count(g.ih, ry);
  f.ow = parity_count(g.iw, rx);
  f.kd = z.len;
  f.kh = y.len;
  f.kw = x.len;
  f.sd = f.sh = f.sw = 1;
  f.pd = z.pad;
  f.ph = y.pad;
  f.pw = x.pad;
  return f;
}

bool Conv3dStridedVjp::phase_empty(int q) const {
  return axis_[0][q >> 2].len == 0 || axis_[1][(q >> 1) & 1].len == 0 || axis_[2][q & 1].len == 0;
}

int Conv3dStridedVjp::first_phase() const {
  for (int q = 0; q < 8; ++q)
    if (!phase_empty(q)) return q;
  return -1;
}

Conv3dRows Conv3dStridedVjp::rows(const ConvGeometry& g) const {
  Conv3dRows r{0, 0};
  int64_t right = 0;
  for (int q = 0; q < 8; ++q) {
    if (phase_empty(q)) continue;
    const ConvGeometry f = phase_geometry(g, q);
    const Conv3dRows p = conv3d_rows(f);
    r.halo = std::max(r.halo, p.halo);
    right = std::max(right, p.wp - p.halo - f.iw);
  }
  r.wp = r.halo + g.ow + right;
  return r;
}

size_t Conv3dStridedVjp::scratch_bytes(const ConvGeometry& g) const {
  const size_t phases = sizeof(float) * static_cast<size_t>(g.cin * g.in_plane());
  const int q0 = first_phase();
  if (q0 < 0) return phases;
  return (phases + 63) / 64 * 64 + phase_[q0].scratch_bytes(phase_geometry(g, q0), rows(g));
}

void Conv3dStridedVjp::run(const float* dy, float* dx, int64_t n, const ConvGeometry& g,
                           std::byte* scratch) const {
  float* ph = reinterpret_cast<float*>(scratch);
  std::byte* packed =
      scratch + (sizeof(float) * static_cast<size_t>(g.cin * g.in_plane()) + 63) / 64 * 64;
  const int q0 = first_phase();  // every phase reads the same dy: repack it once
  const Conv3dRows rw = rows(g);
  for (int64_t b = 0; b < n; ++b) {
    const float* dyb = dy + b * g.cout * g.p();
    float* dxb = dx + b * g.cin * g.in_plane();
    if (q0 >= 0) phase_[q0].pack(dyb, phase_geometry(g, q0), rw, packed);
    // Phase q's image [Cin][nz][ny][nx] at ph + offset[q]; empty sub-kernels
    // give zeros.
    int64_t offset[8];
    bool zero[8];
    int64_t at = 0;
    for (int q = 0; q < 8; ++q) {
      const ConvGeometry f = phase_geometry(g, q);
      offset[q] = at;
      zero[q] = f.kd == 0 || f.kh == 0 || f.kw == 0;
      if (f.od > 0 && f.oh > 0 && f.ow > 0 && !zero[q]) {
        phase_[q].run_packed(packed, rw, nullptr, ph + at, f);
      }
      at += g.cin * f.od * f.oh * f.ow;
    }
    const int64_t nx0 = parity_count(g.iw, 0), nx1 = parity_count(g.iw, 1);
    parallel_for(g.cin * g.id, [&](int64_t i0, int64_t i1) {
      for (int64_t i = i0; i < i1; ++i) {
        const int64_t ci = i / g.id, z = i % g.id;
        const int rz = static_cast<int>(z & 1);
        const int64_t nz = parity_count(g.id, rz);
        for (int64_t y = 0; y < g.ih; ++y) {
          const int ry = static_cast<int>(y & 1);
          const int64_t ny = parity_count(g.ih, ry);
          const int qe = rz * 4 + ry * 2;  // the even-x phase of this row
          const int64_t row = (ci * nz + z / 2) * ny + y / 2;
          const float* ev = zero[qe] ? nullptr : ph + offset[qe] + row * nx0;
          const float* od = zero[qe + 1] || nx1 == 0 ? nullptr : ph + offset[qe + 1] + row * nx1;
          float* out = dxb + (ci * g.id + z) * g.ih * g.iw + y * g.iw;
          if (ev == nullptr && od == nullptr)
            std::memset(out, 0, sizeof(float) * static_cast<size_t>(g.iw));
          else
            f32_interleave_pairs_avx512(ev, od, g.iw, out);
        }
      }
    });
  }
}

}  // namespace grasprt::kernels
