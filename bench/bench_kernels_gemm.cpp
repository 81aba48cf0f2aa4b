// GEMM / linear / batched-matmul benchmarks at the SD U-Net transformer
// shapes (tokens x channels) plus a square 1024^3 product.
#include <memory>

#include "bench/common/kernel_bench.hpp"
#include "engine/rng.hpp"
#include "engine/tensor.hpp"
#include "kernels/linear.hpp"
#include "kernels/matmul.hpp"

namespace {

using grasprt::DType;
using grasprt::Shape;
using grasprt::Tensor;

Tensor random(const Shape& s, uint64_t seed, float scale) {
  Tensor t = Tensor::empty(s, DType::kF32).value();
  grasprt::Philox(seed).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] *= scale;
  return t;
}

// linear: y[m, n] = x[m, k] W[n, k]^T + b.
void register_linear(int64_t m, int64_t k, int64_t n, bool bf16_too = false) {
  const double flops = 2.0 * static_cast<double>(m * n * k);
  const double bytes = 4.0 * static_cast<double>(m * k + n * k + m * n);
  const std::vector<std::pair<std::string, int64_t>> params = {{"m", m}, {"k", k}, {"n", n}};
  auto make = [m, k, n](bool vjp, bool bf16) {
    return [m, k, n, vjp, bf16]() -> std::function<void()> {
      auto lin = std::make_shared<grasprt::kernels::Linear>(
          grasprt::kernels::Linear::create(random({n, k}, 1, 0.05f), random({n}, 2, 1.0f),
                                           grasprt::kernels::KernelPath::kBest, true,
                                           bf16 ? grasprt::kernels::WeightPrecision::kBf16
                                                : grasprt::kernels::WeightPrecision::kF32)
              .value());
      auto x = std::make_shared<Tensor>(random({m, k}, 3, 1.0f));
      auto y = std::make_shared<Tensor>(random({m, n}, 4, 1.0f));
      auto arena = std::make_shared<grasprt::ScratchArena>(lin->scratch_bytes(m));
      if (vjp)
        return [lin, x, y, arena] {
          arena->reset();
          (void)lin->vjp_input(*y, *x, arena.get());
        };
      return [lin, x, y, arena] {
        arena->reset();
        (void)lin->forward(*x, *y, arena.get());
      };
    };
  };
  grasprt::bench::register_kernel_bench({"linear", params, flops, bytes}, make(false, false));
  grasprt::bench::register_kernel_bench({"linear_vjp", params, flops, bytes}, make(true, false));
  if (bf16_too)
    grasprt::bench::register_kernel_bench({"linear_bf16", params, flops, bytes}, make(false, true));
}

// batched matmul c[b] = a[b] b[b] (attention scores: a = q, b = k^T).
void register_bmm(int64_t batch, int64_t m, int64_t k, int64_t n) {
  const double flops = 2.0 * static_cast<double>(batch * m * n * k);
  const double bytes = 4.0 * static_cast<double>(batch * (m * k + k * n + m * n));
  const std::vector<std::pair<std::string, int64_t>> params = {
      {"b", batch}, {"m", m}, {"k", k}, {"n", n}};
  grasprt::bench::register_kernel_bench(
      {"bmm", params, flops, bytes}, [=]() -> std::function<void()> {
        auto a = std::make_shared<Tensor>(random({batch, m, k}, 1, 1.0f));
        auto b = std::make_shared<Tensor>(random({batch, k, n}, 2, 1.0f));
        auto c = std::make_shared<Tensor>(random({batch, m, n}, 3, 1.0f));
        auto arena = std::make_shared<grasprt::ScratchArena>(
            grasprt::kernels::batched_matmul_scratch_bytes(m, n, k));
        return [a, b, c, arena] {
          arena->reset();
          (void)grasprt::kernels::batched_matmul(*a, *b, *c, false, false,
                                                 grasprt::kernels::KernelPath::kBest, arena.get());
        };
      });
}

const bool registered = [] {
  register_linear(1024, 1024, 1024, true);
  // SD U-Net attention projections (q/k/v/out) at 32x32, 16x16, 8x8 tokens
  register_linear(1024, 320, 320);
  register_linear(256, 640, 640);
  register_linear(64, 1280, 1280);
  // feed-forward (GEGLU in, out) and cross-attention K/V from 77 text tokens
  register_linear(1024, 320, 2560, true);
  register_linear(1024, 1280, 320);
  register_linear(77, 768, 320);
  // small config
  register_linear(1024, 64, 64);
  // attention scores q k^T per head (8 heads of 40/80/160 channels)
  register_bmm(8, 1024, 40, 1024);
  register_bmm(8, 256, 80, 256);
  register_bmm(8, 1024, 40, 77);
  return true;
}();

}  // namespace

int main(int argc, char** argv) {
  return grasprt::bench::kernel_bench_main(argc, argv);
}
