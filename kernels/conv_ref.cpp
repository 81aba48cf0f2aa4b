// Reference convolution: the textbook sum, accumulated in double, one output
// element at a time. Slow and obviously right.
#include <algorithm>
#include <cstddef>
#include <vector>

#include "kernels/conv_geometry.hpp"

namespace grasprt::kernels {

template <typename T>
void conv_ref(const T* x, const T* w, const T* bias, T* y, int64_t n, const ConvGeometry& g) {
  for (int64_t b = 0; b < n; ++b) {
    const T* xb = x + b * g.cin * g.in_plane();
    T* yb = y + b * g.cout * g.p();
    for (int64_t co = 0; co < g.cout; ++co)
      for (int64_t od = 0; od < g.od; ++od)
        for (int64_t oh = 0; oh < g.oh; ++oh)
          for (int64_t ow = 0; ow < g.ow; ++ow) {
            double acc = bias ? static_cast<double>(bias[co]) : 0.0;
            for (int64_t ci = 0; ci < g.cin; ++ci)
              for (int64_t a = 0; a < g.kd; ++a)
                for (int64_t bb = 0; bb < g.kh; ++bb)
                  for (int64_t c = 0; c < g.kw; ++c) {
                    const int64_t id = od * g.sd + a - g.pd, ih = oh * g.sh + bb - g.ph,
                                  iw = ow * g.sw + c - g.pw;
                    if (id < 0 || id >= g.id || ih < 0 || ih >= g.ih || iw < 0 || iw >= g.iw)
                      continue;
                    acc += static_cast<double>(
                               w[(((co * g.cin + ci) * g.kd + a) * g.kh + bb) * g.kw + c]) *
                           static_cast<double>(xb[((ci * g.id + id) * g.ih + ih) * g.iw + iw]);
                  }
            yb[(co * g.od + od) * g.oh * g.ow + oh * g.ow + ow] = static_cast<T>(acc);
          }
  }
}

template <typename T>
void conv_vjp_ref(const T* dy, const T* w, T* dx, int64_t n, const ConvGeometry& g) {
  std::vector<double> acc(static_cast<size_t>(g.cin * g.in_plane()));
  for (int64_t b = 0; b < n; ++b) {
    std::fill(acc.begin(), acc.end(), 0.0);
    const T* dyb = dy + b * g.cout * g.p();
    for (int64_t co = 0; co < g.cout; ++co)
      for (int64_t od = 0; od < g.od; ++od)
        for (int64_t oh = 0; oh < g.oh; ++oh)
          for (int64_t ow = 0; ow < g.ow; ++ow) {
            const double gy =
                static_cast<double>(dyb[(co * g.od + od) * g.oh * g.ow + oh * g.ow + ow]);
            for (int64_t ci = 0; ci < g.cin; ++ci)
              for (int64_t a = 0; a < g.kd; ++a)
                for (int64_t bb = 0; bb < g.kh; ++bb)
                  for (int64_t c = 0; c < g.kw; ++c) {
                    const int64_t id = od * g.sd + a - g.pd, ih = oh * g.sh + bb - g.ph,
                                  iw = ow * g.sw + c - g.pw;
                    if (id < 0 || id >= g.id || ih < 0 || ih >= g.ih || iw < 0 || iw >= g.iw)
                      continue;
                    acc[static_cast<size_t>(((ci * g.id + id) * g.ih + ih) * g.iw + iw)] +=
                        static_cast<double>(
                            w[(((co * g.cin + ci) * g.kd + a) * g.kh + bb) * g.kw + c]) *
                        gy;
                  }
          }
    T* dxb = dx + b * g.cin * g.in_plane();
    for (size_t i = 0; i < acc.size(); ++i) dxb[i] = static_cast<T>(acc[i]);
  }
}

template void conv_ref<float>(const float*, const float*, const float*, float*, int64_t,
                              const ConvGeometry&);
template void conv_ref<double>(const double*, const double*, const double*, double*, int64_t,
                               const ConvGeometry&);
template void conv_vjp_ref<float>(const float*, const float*, float*, int64_t, const ConvGeometry&);
template void conv_vjp_ref<double>(const double*, const double*, double*, int64_t,
                                   const ConvGeometry&);

}  // namespace grasprt::kernels
