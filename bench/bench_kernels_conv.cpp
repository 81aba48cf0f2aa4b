// Conv2d / conv3d forward and input-VJP benchmarks at the U-Net, VAE and
// 3-D U-Net shapes (see docs/kernels.md for the table).
#include <memory>

#include "bench/common/kernel_bench.hpp"
#include "engine/rng.hpp"
#include "engine/tensor.hpp"
#include "kernels/conv.hpp"

namespace {

using grasprt::DType;
using grasprt::Shape;
using grasprt::Tensor;
using grasprt::bench::KernelBenchSpec;

struct ConvShape {
  int64_t cin, cout, d, h, w;  // d = 0: conv2d
  int k, s, p;
  bool big = false;  // also benchmark the bf16-weight path
};

Tensor random(const Shape& s, uint64_t seed, float scale) {
  Tensor t = Tensor::empty(s, DType::kF32).value();
  grasprt::Philox(seed).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] *= scale;
  return t;
}

void register_conv(const ConvShape& c) {
  const bool d3 = c.d > 0;
  auto out = [&](int64_t i) { return (i + 2 * c.p - c.k) / c.s + 1; };
  const int64_t od = d3 ? out(c.d) : 1, oh = out(c.h), ow = out(c.w);
  const int64_t taps = (d3 ? c.k : 1) * c.k * c.k;
  const double flops =
      2.0 * static_cast<double>(c.cout * c.cin * taps) * static_cast<double>(od * oh * ow);
  const double in_elems = static_cast<double>(c.cin * (d3 ? c.d : 1) * c.h * c.w);
  const double out_elems = static_cast<double>(c.cout * od * oh * ow);
  const double bytes = 4.0 * (in_elems + out_elems + static_cast<double>(c.cout * c.cin * taps));
  std::vector<std::pair<std::string, int64_t>> params = {
      {"n", 1}, {"cin", c.cin}, {"cout", c.cout}};
  if (d3) params.push_back({"d", c.d});
  params.insert(params.end(), {{"h", c.h}, {"w", c.w}, {"k", c.k}, {"s", c.s}, {"p", c.p}});
  const std::string op = d3 ? "conv3d" : "conv2d";
  auto make = [c, d3](bool vjp, bool bf16) {
    return [c, d3, vjp, bf16]() -> std::function<void()> {
      const Shape ws = d3 ? Shape{c.cout, c.cin, c.k, c.k, c.k} : Shape{c.cout, c.cin, c.k, c.k};
      const Shape xs = d3 ? Shape{1, c.cin, c.d, c.h, c.w} : Shape{1, c.cin, c.h, c.w};
      auto conv = std::make_shared<grasprt::kernels::Conv>(
          grasprt::kernels::Conv::create(random(ws, 1, 0.05f), random({c.cout}, 2, 1.0f),
                                         {c.s, c.p}, grasprt::kernels::KernelPath::kBest, vjp,
                                         bf16 ? grasprt::kernels::WeightPrecision::kBf16
                                              : grasprt::kernels::WeightPrecision::kF32)
              .value());
      auto x = std::make_shared<Tensor>(random(xs, 3, 1.0f));
      auto y = std::make_shared<Tensor>(random(conv->output_shape(xs).value(), 4, 1.0f));
      auto arena = std::make_shared<grasprt::ScratchArena>(conv->scratch_bytes(xs));
      if (vjp) {
        return [conv, x, y, arena] {
          arena->reset();
          (void)conv->vjp_input(*y, *x, arena.get());
        };
      }
      return [conv, x, y, arena] {
        arena->reset();
        (void)conv->forward(*x, *y, arena.get());
      };
    };
  };
  grasprt::bench::register_kernel_bench({op, params, flops, bytes}, make(false, false));
  grasprt::bench::register_kernel_bench({op + "_vjp", params, flops, bytes}, make(true, false));
  if (c.big)
    grasprt::bench::register_kernel_bench({op + "_bf16", params, flops, bytes}, make(false, true));
}

const bool registered = [] {
  const std::vector<ConvShape> shapes = {
      // SD U-Net (resnet 3x3 convs, down-sampling stride-2 convs, 1x1 shortcuts)
      {320, 320, 0, 32, 32, 3, 1, 1, true},
      {640, 640, 0, 16, 16, 3, 1, 1, true},
      {1280, 1280, 0, 8, 8, 3, 1, 1, true},
      {320, 320, 0, 32, 32, 3, 2, 1},
      {640, 640, 0, 16, 16, 3, 2, 1},
      {640, 320, 0, 32, 32, 1, 1, 0},
      {1280, 640, 0, 16, 16, 1, 1, 0},
      // small configs
      {64, 64, 0, 32, 32, 3, 1, 1},
      {128, 128, 0, 16, 16, 3, 1, 1},
      {256, 256, 0, 8, 8, 3, 1, 1},
      // VAE decoder (256x256 image: latents 32x32)
      {512, 512, 0, 32, 32, 3, 1, 1},
      {512, 512, 0, 64, 64, 3, 1, 1, true},
      {256, 256, 0, 128, 128, 3, 1, 1},
      {4, 512, 0, 32, 32, 3, 1, 1},
      // 3-D U-Net (64^3 occupancy)
      {32, 32, 64, 64, 64, 3, 1, 1, true},
      {64, 64, 32, 32, 32, 3, 1, 1},
      {64, 64, 16, 16, 16, 3, 1, 1},
      {32, 64, 64, 64, 64, 3, 2, 1},
      {64, 32, 32, 32, 32, 1, 1, 0},
  };
  for (const ConvShape& s : shapes) register_conv(s);
  return true;
}();

}  // namespace

int main(int argc, char** argv) {
  return grasprt::bench::kernel_bench_main(argc, argv);
}
