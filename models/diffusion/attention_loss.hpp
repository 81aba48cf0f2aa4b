// GraspControl's multi-modal attention loss on given attention maps
// (shared/spec/graspcontrol.md section 3), forward and VJP.
//
//   A   (P, n)  cross-attention probabilities, mean over heads and 16x16 layers
//   SA  (P, P)  self-attention probabilities, same averaging; P = grid * grid
//   A_T = softmax(softmax_scale * A[:, 1 : n-1]) over tokens; key token s -> column s-1
//   each selected map (a column of A_T, a row of SA) as grid x grid (row-major),
//   reflect-padded by 1, convolved with Attend-and-Excite's Gaussian
//   (1-D weights exp(-((x - mu) / (2 sigma))^2), normalised), m = its maximum
//   L_T = sum_s max(0, 1 - m_s)   (max_s instead with worst_token)
//   L_I = sum_h max(0, 1 - m_h)
//   L   = lambda L_T + (1 - lambda) L_I
// Arithmetic is in double internally (the maps are small); the results match
// torch.autograd in float64 to ~1e-7 relative.
#pragma once

#include <span>
#include <vector>

#include "engine/status.hpp"

namespace grasprt::diffusion {

struct AttentionLossOptions {
  double lambda = 0.5;           // weight of L_T; L_I gets 1 - lambda
  int grid = 16;                 // the query grid side; P = grid^2
  bool worst_token = false;      // Attend-and-Excite's max over tokens instead of the sum
  double softmax_scale = 100.0;  // A&E's 100
  double sigma = 0.5;            // A&E's sigma (effective sigma is sqrt(2) * 0.5)
  int kernel_size = 3;           // odd, <= grid
};

struct AttentionLossValue {
  double loss = 0, text_loss = 0, image_loss = 0;  // L, L_T, L_I
  std::vector<double> token_max;                   // m_s per key token, in the given order
  std::vector<double> corner_max;                  // m_h per corner cell, in the given order
};

// The normalised 2-D kernel (size x size, row-major).
std::vector<double> gaussian_kernel_2d(int size, double sigma);

// attention_loss's working memory (double copies of the maps and their
// gradients, the smoothing kernel, the argmax cells). Kept by a caller that
// evaluates the loss repeatedly (GuidanceMemory), so a warmed-up call
// allocates nothing: the vectors only grow.
struct AttentionLossScratch {
  std::vector<double> kernel;    // ks * ks
  std::vector<double> at;        // P * (n - 2): A_T
  std::vector<double> d_at;      // P * (n - 2)
  std::vector<double> d_self;    // P * P (only the corner rows are touched)
  std::vector<int> token_cell;   // argmax (row * grid + col) per key token
  std::vector<int> corner_cell;  // argmax per corner
};

// cross: P * n_tokens floats (row-major (P, n)); self_attn: P * P floats.
// key_tokens: indices into the n-token context, each in [1, n-2];
// corner_cells: cells in [0, P). Either list may be empty (its term is 0).
// If d_cross / d_self are non-empty they receive dL/dA and dL/dSA (sizes as
// the inputs; overwritten). Errors: kShapeMismatch for sizes, kOutOfRange for
// an index outside its range, kInvalidArgument for bad options.
Result<AttentionLossValue> attention_loss(std::span<const float> cross, int n_tokens,
                                          std::span<const float> self_attn,
                                          std::span<const int> key_tokens,
                                          std::span<const int> corner_cells,
                                          const AttentionLossOptions& options,
                                          std::span<float> d_cross = {},
                                          std::span<float> d_self = {});
// The same into `out` (its vectors reused) with the caller's scratch: no
// allocation once both have held this size. Same errors; same bits.
Status attention_loss(std::span<const float> cross, int n_tokens, std::span<const float> self_attn,
                      std::span<const int> key_tokens, std::span<const int> corner_cells,
                      const AttentionLossOptions& options, std::span<float> d_cross,
                      std::span<float> d_self, AttentionLossScratch& scratch,
                      AttentionLossValue& out);

// alpha_i = scale * sqrt(linspace(lo, hi, num_steps)[i]) (A&E's step size).
double guidance_step_size(int step_index, int num_steps, double scale = 20.0, double lo = 1.0,
                          double hi = 0.5);

// Mean over heads and layers of attention probabilities: `maps[l]` holds
// heads[l] * P * K floats (head-major). Every head weighs the same (as
// concatenating all heads then averaging). out: P * K floats.
Status mean_attention_maps(std::span<const std::span<const float>> maps, std::span<const int> heads,
                           int P, int K, std::span<float> out);

}  // namespace grasprt::diffusion
