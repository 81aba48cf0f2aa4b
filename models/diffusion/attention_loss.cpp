#include "models/diffusion/attention_loss.hpp"

#include <algorithm>
#include <cmath>
#include <string>

namespace grasprt::diffusion {
namespace {

int reflect(int i, int n) {
  if (i < 0) return -i;
  if (i >= n) return 2 * (n - 1) - i;
  return i;
}

struct SmoothMax {
  double value = 0;
  int row = 0, col = 0;  // argmax of the smoothed map (first in row-major order)
};

// Max of the reflect-padded, kernel-smoothed grid x grid map `at(cell)`.
template <typename At>
SmoothMax smooth_max(At at, int grid, const std::vector<double>& k, int ks) {
  const int r = ks / 2;
  SmoothMax best;
  best.value = -INFINITY;
  for (int i = 0; i < grid; ++i)
    for (int j = 0; j < grid; ++j) {
      double s = 0;
      for (int a = 0; a < ks; ++a)
        for (int b = 0; b < ks; ++b)
          s += k[static_cast<size_t>(a * ks + b)] *
               at(reflect(i + a - r, grid) * grid + reflect(j + b - r, grid));
      if (s > best.value) best = {s, i, j};
    }
  return best;
}

// Adds g * d(smoothed[row, col]) / d(map) into `acc(cell, value)`.
template <typename Acc>
void smooth_max_backward(const SmoothMax& m, double g, int grid, const std::vector<double>& k,
                         int ks, Acc acc) {
  const int r = ks / 2;
  for (int a = 0; a < ks; ++a)
    for (int b = 0; b < ks; ++b)
      acc(reflect(m.row + a - r, grid) * grid + reflect(m.col + b - r, grid),
          g * k[static_cast<size_t>(a * ks + b)]);
}

}  // namespace

std::vector<double> gaussian_kernel_2d(int size, double sigma) {
  std::vector<double> g(static_cast<size_t>(size));
  const double mu = (size - 1) / 2.0;
  for (int i = 0; i < size; ++i) {
    const double x = (i - mu) / (2 * sigma);
    g[static_cast<size_t>(i)] = std::exp(-x * x);
  }
  std::vector<double> k(static_cast<size_t>(size * size));
  double sum = 0;
  for (int a = 0; a < size; ++a)
    for (int b = 0; b < size; ++b)
      sum += (k[static_cast<size_t>(a * size + b)] =
                  g[static_cast<size_t>(a)] * g[static_cast<size_t>(b)]);
  for (double& v : k) v /= sum;
  return k;
}

Result<AttentionLossValue> attention_loss(std::span<const float> cross, int n,
                                          std::span<const float> self_attn,
                                          std::span<const int> key_tokens,
                                          std::span<const int> corner_cells,
                                          const AttentionLossOptions& o, std::span<float> d_cross,
                                          std::span<float> d_self) {
  const int grid = o.grid;
  if (grid < 2 || o.kernel_size < 1 || o.kernel_size % 2 == 0 || o.kernel_size / 2 >= grid ||
      !(o.sigma > 0))
    return make_error(ErrorCode::kInvalidArgument,
                      "attention loss: need grid >= 2 and an odd kernel_size < grid, sigma > 0");
  const size_t P = static_cast<size_t>(grid) * static_cast<size_t>(grid);
  if (n < 3)
    return make_error(ErrorCode::kShapeMismatch,
                      "attention loss: need at least 3 context tokens, got " + std::to_string(n));
  const size_t N = static_cast<size_t>(n);
  if (cross.size() != P * N)
    return make_error(ErrorCode::kShapeMismatch,
                      "attention loss: cross-attention map has " + std::to_string(cross.size()) +
                          " values, expected " + std::to_string(P) + " x " + std::to_string(n));
  if (self_attn.size() != P * P && !(corner_cells.empty() && self_attn.empty()))
    return make_error(ErrorCode::kShapeMismatch,
                      "attention loss: self-attention map has " + std::to_string(self_attn.size()) +
                          " values, expected " + std::to_string(P) + " x " + std::to_string(P));
  if (!d_cross.empty() && d_cross.size() != cross.size())
    return make_error(ErrorCode::kShapeMismatch,
                      "attention loss: d_cross size differs from the cross map");
  if (!d_self.empty() && d_self.size() != self_attn.size())
    return make_error(ErrorCode::kShapeMismatch,
                      "attention loss: d_self size differs from the self map");
  for (int s : key_tokens)
    if (s < 1 || s > n - 2)
      return make_error(ErrorCode::kOutOfRange,
                        "attention loss: key token index " + std::to_string(s) + " outside [1, " +
                            std::to_string(n - 2) +
                            "] (start token and last position are dropped)");
  for (int h : corner_cells)
    if (h < 0 || static_cast<size_t>(h) >= P)
      return make_error(ErrorCode::kOutOfRange, "attention loss: corner cell " + std::to_string(h) +
                                                    " outside [0, " + std::to_string(P) + ")");

  const int ks = o.kernel_size;
  const std::vector<double> k = gaussian_kernel_2d(ks, o.sigma);
  const size_t C = N - 2;  // token columns kept: 1 .. n-2
  AttentionLossValue v;

  // A_T = softmax(scale * A[:, 1:n-1]) per row, in double.
  std::vector<double> at;
  if (!key_tokens.empty()) {
    at.resize(P * C);
    for (size_t p = 0; p < P; ++p) {
      const float* row = cross.data() + p * N + 1;
      double mx = -INFINITY;
      for (size_t c = 0; c < C; ++c) mx = std::max(mx, o.softmax_scale * row[c]);
      double sum = 0;
      for (size_t c = 0; c < C; ++c)
        sum += (at[p * C + c] = std::exp(o.softmax_scale * row[c] - mx));
      for (size_t c = 0; c < C; ++c) at[p * C + c] /= sum;
    }
  }
  std::vector<SmoothMax> tok_max;
  for (int s : key_tokens) {
    const size_t col = static_cast<size_t>(s - 1);
    tok_max.push_back(
        smooth_max([&](int cell) { return at[static_cast<size_t>(cell) * C + col]; }, grid, k, ks));
    v.token_max.push_back(tok_max.back().value);
  }
  std::vector<SmoothMax> cor_max;
  for (int h : corner_cells) {
    const float* row = self_attn.data() + static_cast<size_t>(h) * P;
    cor_max.push_back(
        smooth_max([&](int cell) { return static_cast<double>(row[cell]); }, grid, k, ks));
    v.corner_max.push_back(cor_max.back().value);
  }
  // Hinges; gradient weights dL/dm (as torch: clamp passes the gradient where 1 - m > 0).
  std::vector<double> g_tok(tok_max.size(), 0.0), g_cor(cor_max.size(), 0.0);
  if (o.worst_token) {
    size_t worst = 0;
    double wv = -INFINITY;
    for (size_t i = 0; i < tok_max.size(); ++i) {
      const double hng = std::max(0.0, 1.0 - tok_max[i].value);
      if (hng > wv) wv = hng, worst = i;
    }
    if (!tok_max.empty()) {
      v.text_loss = wv;
      if (1.0 - tok_max[worst].value > 0) g_tok[worst] = -o.lambda;
    }
  } else {
    for (size_t i = 0; i < tok_max.size(); ++i) {
      v.text_loss += std::max(0.0, 1.0 - tok_max[i].value);
      if (1.0 - tok_max[i].value > 0) g_tok[i] = -o.lambda;
    }
  }
  for (size_t i = 0; i < cor_max.size(); ++i) {
    v.image_loss += std::max(0.0, 1.0 - cor_max[i].value);
    if (1.0 - cor_max[i].value > 0) g_cor[i] = -(1.0 - o.lambda);
  }
  v.loss = o.lambda * v.text_loss + (1.0 - o.lambda) * v.image_loss;

  if (!d_cross.empty()) {
    std::fill(d_cross.begin(), d_cross.end(), 0.0f);
    if (!key_tokens.empty()) {
      std::vector<double> d_at(P * C, 0.0);
      for (size_t i = 0; i < tok_max.size(); ++i) {
        if (g_tok[i] == 0) continue;
        const size_t col = static_cast<size_t>(key_tokens[i] - 1);
        smooth_max_backward(tok_max[i], g_tok[i], grid, k, ks, [&](int cell, double g) {
          d_at[static_cast<size_t>(cell) * C + col] += g;
        });
      }
      for (size_t p = 0; p < P; ++p) {  // softmax VJP per row, then the scale
        double dot = 0;
        for (size_t c = 0; c < C; ++c) dot += d_at[p * C + c] * at[p * C + c];
        for (size_t c = 0; c < C; ++c)
          d_cross[p * N + 1 + c] =
              static_cast<float>(o.softmax_scale * at[p * C + c] * (d_at[p * C + c] - dot));
      }
    }
  }
  if (!d_self.empty()) {
    std::vector<double> d(self_attn.size(), 0.0);
    for (size_t i = 0; i < cor_max.size(); ++i) {
      if (g_cor[i] == 0) continue;
      const size_t base = static_cast<size_t>(corner_cells[i]) * P;
      smooth_max_backward(cor_max[i], g_cor[i], grid, k, ks,
                          [&](int cell, double g) { d[base + static_cast<size_t>(cell)] += g; });
    }
    for (size_t i = 0; i < d.size(); ++i) d_self[i] = static_cast<float>(d[i]);
  }
  return v;
}

double guidance_step_size(int i, int num_steps, double scale, double lo, double hi) {
  const double f = num_steps > 1 ? lo + (hi - lo) * i / (num_steps - 1) : lo;
  return scale * std::sqrt(f);
}

Status mean_attention_maps(std::span<const std::span<const float>> maps, std::span<const int> heads,
                           int P, int K, std::span<float> out) {
  const size_t pk = static_cast<size_t>(P) * static_cast<size_t>(K);
  if (maps.size() != heads.size() || maps.empty())
    return make_error(ErrorCode::kInvalidArgument,
                      "mean_attention_maps: need one head count per map and >= 1 map");
  if (out.size() != pk)
    return make_error(ErrorCode::kShapeMismatch, "mean_attention_maps: out must hold P * K values");
  std::vector<double> acc(pk, 0.0);
  int total = 0;
  for (size_t l = 0; l < maps.size(); ++l) {
    if (heads[l] < 1 || maps[l].size() != static_cast<size_t>(heads[l]) * pk)
      return make_error(ErrorCode::kShapeMismatch, "mean_attention_maps: map " + std::to_string(l) +
                                                       " has " + std::to_string(maps[l].size()) +
                                                       " values, expected heads x P x K");
    for (size_t i = 0; i < maps[l].size(); ++i) acc[i % pk] += maps[l][i];
    total += heads[l];
  }
  for (size_t i = 0; i < pk; ++i) out[i] = static_cast<float>(acc[i] / total);
  return Status::ok();
}

}  // namespace grasprt::diffusion
