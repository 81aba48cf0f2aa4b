#include "models/diffusion/attention_loss.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "engine/threads.hpp"

namespace grasprt::diffusion {
namespace {

// Rows of the 256-cell maps per work item: the f64 softmax of 256 rows x
// ~75 tokens (~19K exp, ~0.4 ms) is the largest serial part of a guided
// step at the small config (docs/diffusion.md "Session 6"); per row the
// same operations in the same order, so any split gives the same bits.
constexpr int64_t kRowGrain = 16;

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
SmoothMax smooth_max(At at, int grid, const double* k, int ks) {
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
void smooth_max_backward(int row, int col, double g, int grid, const double* k, int ks, Acc acc) {
  const int r = ks / 2;
  for (int a = 0; a < ks; ++a)
    for (int b = 0; b < ks; ++b)
      acc(reflect(row + a - r, grid) * grid + reflect(col + b - r, grid),
          g * k[static_cast<size_t>(a * ks + b)]);
}

// gaussian_kernel_2d into k (size * size values), without a temporary.
void fill_gaussian_kernel_2d(int size, double sigma, std::vector<double>& k) {
  k.resize(static_cast<size_t>(size * size));
  const double mu = (size - 1) / 2.0;
  auto g = [&](int i) {
    const double x = (i - mu) / (2 * sigma);
    return std::exp(-x * x);
  };
  double sum = 0;
  for (int a = 0; a < size; ++a)
    for (int b = 0; b < size; ++b) sum += (k[static_cast<size_t>(a * size + b)] = g(a) * g(b));
  for (double& v : k) v /= sum;
}

}  // namespace

std::vector<double> gaussian_kernel_2d(int size, double sigma) {
  std::vector<double> k;
  fill_gaussian_kernel_2d(size, sigma, k);
  return k;
}

Result<AttentionLossValue> attention_loss(std::span<const float> cross, int n,
                                          std::span<const float> self_attn,
                                          std::span<const int> key_tokens,
                                          std::span<const int> corner_cells,
                                          const AttentionLossOptions& o, std::span<float> d_cross,
                                          std::span<float> d_self) {
  AttentionLossScratch scratch;
  AttentionLossValue v;
  GRASPRT_RETURN_IF_ERROR(attention_loss(cross, n, self_attn, key_tokens, corner_cells, o, d_cross,
                                         d_self, scratch, v));
  return v;
}

Status attention_loss(std::span<const float> cross, int n, std::span<const float> self_attn,
                      std::span<const int> key_tokens, std::span<const int> corner_cells,
                      const AttentionLossOptions& o, std::span<float> d_cross,
                      std::span<float> d_self, AttentionLossScratch& sc, AttentionLossValue& v) {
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
  fill_gaussian_kernel_2d(ks, o.sigma, sc.kernel);
  const double* k = sc.kernel.data();
  const size_t C = N - 2;  // token columns kept: 1 .. n-2
  v.loss = v.text_loss = v.image_loss = 0;
  v.token_max.clear();
  v.corner_max.clear();
  sc.token_cell.clear();
  sc.corner_cell.clear();

  // A_T = softmax(scale * A[:, 1:n-1]) per row, in double.
  std::vector<double>& at = sc.at;
  if (!key_tokens.empty()) {
    at.resize(P * C);
    parallel_for(
        static_cast<int64_t>(P),
        [&](int64_t p0, int64_t p1) {
          for (auto p = static_cast<size_t>(p0); p < static_cast<size_t>(p1); ++p) {
            const float* row = cross.data() + p * N + 1;
            double mx = -INFINITY;
            for (size_t c = 0; c < C; ++c) mx = std::max(mx, o.softmax_scale * row[c]);
            double sum = 0;
            for (size_t c = 0; c < C; ++c)
              sum += (at[p * C + c] = std::exp(o.softmax_scale * row[c] - mx));
            for (size_t c = 0; c < C; ++c) at[p * C + c] /= sum;
          }
        },
        kRowGrain);
  }
  for (int s : key_tokens) {
    const size_t col = static_cast<size_t>(s - 1);
    const SmoothMax m =
        smooth_max([&](int cell) { return at[static_cast<size_t>(cell) * C + col]; }, grid, k, ks);
    v.token_max.push_back(m.value);
    sc.token_cell.push_back(m.row * grid + m.col);
  }
  for (int h : corner_cells) {
    const float* row = self_attn.data() + static_cast<size_t>(h) * P;
    const SmoothMax m =
        smooth_max([&](int cell) { return static_cast<double>(row[cell]); }, grid, k, ks);
    v.corner_max.push_back(m.value);
    sc.corner_cell.push_back(m.row * grid + m.col);
  }
  // Hinges; gradient weights dL/dm (as torch: clamp passes the gradient where
  // 1 - m > 0). Text: every token, or only the worst one.
  const size_t nt = v.token_max.size();
  size_t worst = 0;
  if (o.worst_token) {
    double wv = -INFINITY;
    for (size_t i = 0; i < nt; ++i) {
      const double hng = std::max(0.0, 1.0 - v.token_max[i]);
      if (hng > wv) wv = hng, worst = i;
    }
    if (nt > 0) v.text_loss = wv;
  } else {
    for (size_t i = 0; i < nt; ++i) v.text_loss += std::max(0.0, 1.0 - v.token_max[i]);
  }
  auto g_tok = [&](size_t i) {
    if (o.worst_token && i != worst) return 0.0;
    return 1.0 - v.token_max[i] > 0 ? -o.lambda : 0.0;
  };
  auto g_cor = [&](size_t i) { return 1.0 - v.corner_max[i] > 0 ? -(1.0 - o.lambda) : 0.0; };
  for (size_t i = 0; i < v.corner_max.size(); ++i)
    v.image_loss += std::max(0.0, 1.0 - v.corner_max[i]);
  v.loss = o.lambda * v.text_loss + (1.0 - o.lambda) * v.image_loss;

  if (!d_cross.empty()) {
    if (key_tokens.empty()) std::fill(d_cross.begin(), d_cross.end(), 0.0f);
    if (!key_tokens.empty()) {
      std::vector<double>& d_at = sc.d_at;
      d_at.assign(P * C, 0.0);
      for (size_t i = 0; i < nt; ++i) {
        const double g = g_tok(i);
        if (g == 0) continue;
        const size_t col = static_cast<size_t>(key_tokens[i] - 1);
        smooth_max_backward(
            sc.token_cell[i] / grid, sc.token_cell[i] % grid, g, grid, k, ks,
            [&](int cell, double gv) { d_at[static_cast<size_t>(cell) * C + col] += gv; });
      }
      parallel_for(
          static_cast<int64_t>(P),
          [&](int64_t p0, int64_t p1) {
            for (auto p = static_cast<size_t>(p0); p < static_cast<size_t>(p1); ++p) {
              // softmax VJP per row, then the scale; columns 0 and n-1 get 0
              double dot = 0;
              for (size_t c = 0; c < C; ++c) dot += d_at[p * C + c] * at[p * C + c];
              float* dr = d_cross.data() + p * N;
              dr[0] = 0.0f;
              dr[N - 1] = 0.0f;
              for (size_t c = 0; c < C; ++c)
                dr[1 + c] =
                    static_cast<float>(o.softmax_scale * at[p * C + c] * (d_at[p * C + c] - dot));
            }
          },
          kRowGrain);
    }
  }
  if (!d_self.empty()) {
    // Only the corners' rows receive gradient: zero and convert just those
    // (the rest of d_self is 0, as the double map's would be).
    std::vector<double>& d = sc.d_self;
    d.resize(self_attn.size());
    parallel_for(
        static_cast<int64_t>(P),
        [&](int64_t p0, int64_t p1) {
          std::fill(d_self.begin() + static_cast<std::ptrdiff_t>(static_cast<size_t>(p0) * P),
                    d_self.begin() + static_cast<std::ptrdiff_t>(static_cast<size_t>(p1) * P),
                    0.0f);
        },
        kRowGrain);
    for (int h : corner_cells)
      std::fill_n(d.begin() + static_cast<std::ptrdiff_t>(static_cast<size_t>(h) * P), P, 0.0);
    for (size_t i = 0; i < v.corner_max.size(); ++i) {
      const double g = g_cor(i);
      if (g == 0) continue;
      const size_t base = static_cast<size_t>(corner_cells[i]) * P;
      smooth_max_backward(sc.corner_cell[i] / grid, sc.corner_cell[i] % grid, g, grid, k, ks,
                          [&](int cell, double gv) { d[base + static_cast<size_t>(cell)] += gv; });
    }
    for (int h : corner_cells) {
      const size_t base = static_cast<size_t>(h) * P;
      for (size_t c = 0; c < P; ++c) d_self[base + c] = static_cast<float>(d[base + c]);
    }
  }
  return Status::ok();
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
