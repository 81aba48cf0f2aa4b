// 2-D Gaussian smoothing of maps with reflect padding, as Attend-and-Excite
// smooths its 16x16 attention maps (utils/gaussian_smoothing.py):
//   pad = k / 2 on each side, mode 'reflect' (edge not repeated),
//   1-D weights w_i ∝ exp(-((i - (k-1)/2) / (2 sigma))^2) (A&E's formula;
//   `ae_formula = false` gives the textbook exp(-(i-m)^2 / (2 sigma^2))),
//   normalised; the 2-D kernel is w ⊗ w; a 'valid' conv restores H x W.
//   k = 3, sigma = 0.5 gives w = [0.211942, 0.576117, 0.211942].
// x, y: (B, H, W) contiguous, H and W > k / 2; VJP is the transposed
// operation (reflected taps scatter back).
#pragma once

#include <array>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "kernels/kernel_path.hpp"

namespace grasprt::kernels {

struct GaussianSmoothParams {
  int kernel_size = 3;  // odd, <= 15
  double sigma = 0.5;
  bool ae_formula = true;
};

// The normalised 1-D weights (first kernel_size entries used).
std::array<double, 15> gaussian_weights(const GaussianSmoothParams& p);

Status gaussian_smooth(const Tensor& x, const GaussianSmoothParams& p, Tensor& y,
                       KernelPath path = KernelPath::kBest);
Status gaussian_smooth_vjp(const GaussianSmoothParams& p, const Tensor& dy, Tensor& dx,
                           KernelPath path = KernelPath::kBest);

}  // namespace grasprt::kernels
