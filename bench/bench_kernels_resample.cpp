// Memory-bound resampling benchmarks: average-pool /2, nearest x2 upsample,
// channel concat, at U-Net / 3-D U-Net sizes (reported as GB/s).
#include <memory>

#include "bench/common/kernel_bench.hpp"
#include "engine/rng.hpp"
#include "engine/tensor.hpp"
#include "kernels/concat.hpp"
#include "kernels/resample.hpp"

namespace {

using grasprt::DType;
using grasprt::Shape;
using grasprt::Tensor;

Tensor random(const Shape& s, uint64_t seed) {
  Tensor t = Tensor::empty(s, DType::kF32).value();
  grasprt::Philox(seed).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  return t;
}

Shape nchw(int64_t c, int64_t d, int64_t h, int64_t w) {
  return d > 0 ? Shape{1, c, d, h, w} : Shape{1, c, h, w};
}

std::vector<std::pair<std::string, int64_t>> params_of(int64_t c, int64_t d, int64_t h, int64_t w) {
  std::vector<std::pair<std::string, int64_t>> p = {{"n", 1}, {"c", c}};
  if (d > 0) p.push_back({"d", d});
  p.insert(p.end(), {{"h", h}, {"w", w}});
  return p;
}

void register_shape(int64_t c, int64_t d, int64_t h, int64_t w) {
  const double in = 4.0 * static_cast<double>(c * (d > 0 ? d : 1) * h * w);
  const double small = in / (d > 0 ? 8 : 4);
  const auto params = params_of(c, d, h, w);
  const std::string dim = d > 0 ? "3d" : "2d";
  grasprt::bench::register_kernel_bench(
      {"avg_pool" + dim, params, 0, in + small}, [=]() -> std::function<void()> {
        auto x = std::make_shared<Tensor>(random(nchw(c, d, h, w), 1));
        auto y = std::make_shared<Tensor>(random(nchw(c, d > 0 ? d / 2 : 0, h / 2, w / 2), 2));
        return [x, y] { (void)grasprt::kernels::avg_pool_down(*x, *y, 2); };
      });
  grasprt::bench::register_kernel_bench(
      {"upsample" + dim, params, 0, in + small}, [=]() -> std::function<void()> {
        auto x = std::make_shared<Tensor>(random(nchw(c, d > 0 ? d / 2 : 0, h / 2, w / 2), 1));
        auto y = std::make_shared<Tensor>(random(nchw(c, d, h, w), 2));
        return [x, y] { (void)grasprt::kernels::upsample_nearest2x(*x, *y); };
      });
  grasprt::bench::register_kernel_bench(
      {"concat" + dim, params, 0, 2 * in}, [=]() -> std::function<void()> {
        auto parts = std::make_shared<std::vector<Tensor>>();
        parts->push_back(random(nchw(c / 2, d, h, w), 1));
        parts->push_back(random(nchw(c - c / 2, d, h, w), 2));
        auto y = std::make_shared<Tensor>(random(nchw(c, d, h, w), 3));
        return [parts, y] { (void)grasprt::kernels::concat_channels(*parts, *y); };
      });
}

const bool registered = [] {
  register_shape(320, 0, 64, 64);
  register_shape(640, 0, 32, 32);
  register_shape(1280, 0, 16, 16);
  register_shape(32, 64, 64, 64);
  register_shape(64, 0, 32, 32);
  return true;
}();

}  // namespace

int main(int argc, char** argv) {
  return grasprt::bench::kernel_bench_main(argc, argv);
}
