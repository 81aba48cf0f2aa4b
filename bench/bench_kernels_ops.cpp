// Benchmarks of the kernels-ops ops (norms, activations, softmax, add,
// attention, smoothing) and their VJPs at U-Net / VAE / 3-D U-Net shapes.
// Memory-bound ops report GB/s from compulsory traffic; attention reports
// GFLOP/s (2 per multiply-add of its matrix products). Anchors:
// bench/anchors/torch_ops.py.
#include <memory>

#include "bench/common/kernel_bench.hpp"
#include "engine/rng.hpp"
#include "engine/tensor.hpp"
#include "kernels/activations.hpp"
#include "kernels/attention.hpp"
#include "kernels/elementwise.hpp"
#include "kernels/gaussian_smooth.hpp"
#include "kernels/norm.hpp"
#include "kernels/softmax.hpp"

namespace {

using grasprt::DType;
using grasprt::Shape;
using grasprt::Tensor;
namespace k = grasprt::kernels;
using Params = std::vector<std::pair<std::string, int64_t>>;

std::shared_ptr<Tensor> rnd(const Shape& s, uint64_t seed) {
  auto t = std::make_shared<Tensor>(Tensor::empty(s, DType::kF32).value());
  grasprt::Philox(seed).fill_normal(t->data<float>(), static_cast<size_t>(t->numel()));
  return t;
}

void reg(const std::string& op, const Params& p, double flops, double bytes,
         grasprt::bench::KernelSetup setup) {
  grasprt::bench::register_kernel_bench({op, p, flops, bytes}, std::move(setup));
}

void group_norm(int64_t c, int64_t d, int64_t h, int64_t w) {
  const Shape s = d > 0 ? Shape{1, c, d, h, w} : Shape{1, c, h, w};
  Params p = {{"n", 1}, {"c", c}};
  if (d > 0) p.push_back({"d", d});
  p.insert(p.end(), {{"h", h}, {"w", w}, {"g", 32}});
  const double n = static_cast<double>(s.numel()) * 4;
  for (int silu = 0; silu < 2; ++silu) {
    Params ps = p;
    ps.push_back({"silu", silu});
    const k::GroupNormParams gp{32, 1e-5, silu != 0};
    reg("group_norm", ps, 0, 2 * n, [=] {
      auto x = rnd(s, 1), y = rnd(s, 2), g = rnd({c}, 3), b = rnd({c}, 4);
      return std::function<void()>([=] { (void)k::group_norm(*x, *g, *b, gp, *y); });
    });
    // with the forward's saved [mean, rstd] per group, as the tape (and the
    // torch anchor's autograd graph) keep them
    reg("group_norm_vjp", ps, 0, 3 * n, [=] {
      auto x = rnd(s, 1), dy = rnd(s, 2), dx = rnd(s, 5), g = rnd({c}, 3), b = rnd({c}, 4);
      auto st = rnd({32, 2}, 6);
      (void)k::group_norm(*x, *g, *b, gp, *dx, k::KernelPath::kBest, st.get());
      return std::function<void()>([=] {
        (void)k::group_norm_vjp(*x, *g, *b, gp, *dy, *dx, k::KernelPath::kBest, st.get());
      });
    });
  }
}

void layer_norm(int64_t l, int64_t c) {
  const Shape s{1, l, c};
  const Params p = {{"n", 1}, {"l", l}, {"c", c}};
  const double n = static_cast<double>(s.numel()) * 4;
  reg("layer_norm", p, 0, 2 * n, [=] {
    auto x = rnd(s, 1), y = rnd(s, 2), g = rnd({c}, 3), b = rnd({c}, 4);
    return std::function<void()>([=] { (void)k::layer_norm(*x, *g, *b, 1e-5, *y); });
  });
  reg("layer_norm_vjp", p, 0, 3 * n, [=] {
    auto x = rnd(s, 1), dy = rnd(s, 2), dx = rnd(s, 5), g = rnd({c}, 3), b = rnd({c}, 4);
    return std::function<void()>([=] { (void)k::layer_norm_vjp(*x, *g, *b, 1e-5, *dy, *dx); });
  });
}

void elementwise(int64_t c, int64_t h, int64_t w) {
  const Shape s{1, c, h, w};
  const Params p = {{"n", 1}, {"c", c}, {"h", h}, {"w", w}};
  const double n = static_cast<double>(s.numel()) * 4;
  for (auto act : {k::Activation::kSilu, k::Activation::kGelu}) {
    const std::string name = k::activation_name(act);
    reg(name, p, 0, 2 * n, [=] {
      auto x = rnd(s, 1), y = rnd(s, 2);
      return std::function<void()>([=] { (void)k::activation(act, *x, *y); });
    });
    reg(name + "_vjp", p, 0, 3 * n, [=] {
      auto x = rnd(s, 1), dy = rnd(s, 2), dx = rnd(s, 3);
      return std::function<void()>([=] { (void)k::activation_vjp(act, *x, *dy, *dx); });
    });
  }
  reg("add", p, 0, 3 * n, [=] {
    auto a = rnd(s, 1), b = rnd(s, 2), y = rnd(s, 3);
    return std::function<void()>([=] { (void)k::binary(k::BinaryOp::kAdd, *a, *b, *y); });
  });
  reg("add_bcast", p, 0, 2 * n, [=] {  // + (1, C, 1, 1): the time-embedding add
    auto a = rnd(s, 1), b = rnd({1, c, 1, 1}, 2), y = rnd(s, 3);
    return std::function<void()>([=] { (void)k::binary(k::BinaryOp::kAdd, *a, *b, *y); });
  });
  reg("add_bcast_vjp", p, 0, 2 * n, [=] {  // da = dout, db = sum over H, W
    auto a = rnd(s, 1), b = rnd({1, c, 1, 1}, 2), dy = rnd(s, 3), da = rnd(s, 4),
         db = rnd({1, c, 1, 1}, 5);
    return std::function<void()>(
        [=] { (void)k::binary_vjp(k::BinaryOp::kAdd, *a, *b, *dy, da.get(), db.get()); });
  });
  // da aliasing dout (the identity VJP is not copied): torch's autograd
  // work, db = sum over H, W only (reads dout once)
  Params pa = p;
  pa.push_back({"alias", 1});
  reg("add_bcast_vjp", pa, 0, n, [=] {
    auto a = rnd(s, 1), b = rnd({1, c, 1, 1}, 2), dy = rnd(s, 3), db = rnd({1, c, 1, 1}, 5);
    return std::function<void()>([=] {
      Tensor da = *dy;  // a view of dout's storage
      (void)k::binary_vjp(k::BinaryOp::kAdd, *a, *b, *dy, &da, db.get());
    });
  });
}

void geglu(int64_t l, int64_t hdim) {
  const Params p = {{"n", 1}, {"l", l}, {"h", hdim}};
  const double n = static_cast<double>(l * hdim) * 4;
  reg("geglu", p, 0, 3 * n, [=] {
    auto x = rnd({1, l, 2 * hdim}, 1), y = rnd({1, l, hdim}, 2);
    return std::function<void()>([=] { (void)k::geglu(*x, *y); });
  });
  reg("geglu_vjp", p, 0, 5 * n, [=] {
    auto x = rnd({1, l, 2 * hdim}, 1), dy = rnd({1, l, hdim}, 2), dx = rnd({1, l, 2 * hdim}, 3);
    return std::function<void()>([=] { (void)k::geglu_vjp(*x, *dy, *dx); });
  });
}

void softmax(int64_t rows, int64_t n) {
  const Params p = {{"rows", rows}, {"n", n}};
  const double b = static_cast<double>(rows * n) * 4;
  reg("softmax", p, 0, 2 * b, [=] {
    auto x = rnd({rows, n}, 1), y = rnd({rows, n}, 2);
    return std::function<void()>([=] { (void)k::softmax(*x, 1.0, *y); });
  });
  reg("softmax_vjp", p, 0, 3 * b, [=] {
    auto x = rnd({rows, n}, 1), y = rnd({rows, n}, 2), dy = rnd({rows, n}, 3),
         dx = rnd({rows, n}, 4);
    (void)k::softmax(*x, 1.0, *y);
    return std::function<void()>([=] { (void)k::softmax_vjp(*y, 1.0, *dy, *dx); });
  });
}

// savedp: the forward also saves the per-head probabilities (B, H, Lq, Lk)
// and the VJP reads them instead of recomputing S = q k^T (what a taped pass
// with short key sequences does; torch's autograd saves them too).
void attention(int64_t lq, int64_t lk, int64_t c, int64_t heads, bool probs, bool savedp = false) {
  Params p = {{"b", 1}, {"lq", lq},       {"lk", lk},
              {"c", c}, {"heads", heads}, {"probs", probs ? 1 : 0}};
  if (savedp) p.push_back({"savedp", 1});
  const double qk = 2.0 * static_cast<double>(lq * lk * c);  // over all heads: 2 L L d H
  const k::AttentionParams ap{heads, 0, false};
  // q k^T and P v; the exported map is an epilogue of the whole-row softmax
  // (no S recompute) for these key lengths (<= 1024)
  reg("attention", p, 2 * qk, 0, [=] {
    auto q = rnd({1, lq, c}, 1), kk = rnd({1, lk, c}, 2), v = rnd({1, lk, c}, 3),
         o = rnd({1, lq, c}, 4), l = rnd({1, heads, lq}, 5);
    auto pr = rnd({1, lq, lk}, 6);
    auto hp =
        savedp ? rnd(k::attention_saved_probs_shape(q->shape(), kk->shape(), ap), 11) : nullptr;
    auto arena = std::make_shared<grasprt::ScratchArena>(
        k::attention_scratch_bytes(q->shape(), kk->shape(), v->shape(), ap, false));
    return std::function<void()>([=] {
      arena->reset();
      (void)k::attention(*q, *kk, *v, ap, *o, l.get(), probs ? pr.get() : nullptr,
                         k::KernelPath::kBest, arena.get(), hp.get());
    });
  });
  // VJP: S recompute, dP, dV, dK, dQ (+ one S pass for the probs cotangent);
  // with saved probabilities: dP, dV, dK, dQ only
  reg("attention_vjp", p, savedp ? 4 * qk : 5 * qk + (probs ? qk : 0), 0, [=] {
    auto q = rnd({1, lq, c}, 1), kk = rnd({1, lk, c}, 2), v = rnd({1, lk, c}, 3),
         o = rnd({1, lq, c}, 4), l = rnd({1, heads, lq}, 5);
    auto dout = rnd({1, lq, c}, 6), dpr = rnd({1, lq, lk}, 7), dq = rnd({1, lq, c}, 8),
         dk = rnd({1, lk, c}, 9), dv = rnd({1, lk, c}, 10);
    auto hp =
        savedp ? rnd(k::attention_saved_probs_shape(q->shape(), kk->shape(), ap), 11) : nullptr;
    (void)k::attention(*q, *kk, *v, ap, *o, l.get(), nullptr, k::KernelPath::kBest, nullptr,
                       hp.get());
    auto arena = std::make_shared<grasprt::ScratchArena>(
        k::attention_scratch_bytes(q->shape(), kk->shape(), v->shape(), ap, true));
    return std::function<void()>([=] {
      arena->reset();
      (void)k::attention_vjp(*q, *kk, *v, *o, *l, ap, *dout, Tensor(), probs ? *dpr : Tensor(),
                             {dq.get(), dk.get(), dv.get()}, k::KernelPath::kBest, arena.get(),
                             hp ? *hp : Tensor());
    });
  });
}

void smoothing(int64_t maps) {
  const Params p = {{"maps", maps}, {"h", 16}, {"w", 16}};
  const double b = static_cast<double>(maps * 256) * 4;
  reg("gaussian_smooth", p, 0, 2 * b, [=] {
    auto x = rnd({maps, 16, 16}, 1), y = rnd({maps, 16, 16}, 2);
    return std::function<void()>([=] { (void)k::gaussian_smooth(*x, {}, *y); });
  });
}

const bool registered = [] {
  // SD U-Net levels (and the small-config / VAE / 3-D U-Net shapes)
  group_norm(320, 0, 32, 32);
  group_norm(640, 0, 16, 16);
  group_norm(1280, 0, 8, 8);
  group_norm(128, 0, 64, 64);
  group_norm(32, 32, 32, 32);
  group_norm(64, 16, 16, 16);
  layer_norm(1024, 320);
  layer_norm(256, 640);
  layer_norm(64, 1280);
  elementwise(320, 32, 32);
  elementwise(1280, 8, 8);
  elementwise(128, 256, 256);  // VAE decoder at 512 px: 32 MiB, from DRAM
  group_norm(128, 0, 256, 256);
  geglu(1024, 1280);
  geglu(256, 2560);
  softmax(8 * 256, 77);
  softmax(8 * 256, 256);
  attention(1024, 1024, 320, 8, false);  // SD 32x32 self
  attention(1024, 77, 320, 8, false);    // SD 32x32 cross
  attention(256, 256, 640, 8, true);     // SD 16x16 self, maps exported (guidance)
  attention(256, 77, 640, 8, true);      // SD 16x16 cross, maps exported (guidance)
  attention(64, 64, 1280, 8, false);     // SD 8x8
  attention(1024, 1024, 512, 1, false);  // VAE mid-block at a 32x32 latent
  attention(512, 512, 128, 4, false);    // 3-D U-Net self-attention at 8^3
  // the same shapes with per-head probabilities saved by the forward for the VJP
  attention(1024, 1024, 320, 8, false, true);
  attention(1024, 77, 320, 8, false, true);
  attention(256, 256, 640, 8, true, true);
  attention(256, 77, 640, 8, true, true);
  attention(64, 64, 1280, 8, false, true);
  attention(1024, 1024, 512, 1, false, true);
  attention(512, 512, 128, 4, false, true);
  // the small diffusion config (block_out 32/48/64, 4 heads: head dims 8/12/16,
  // 16x16 latent, 77 context tokens), plain and as the guided step's tape runs it
  // (saved P); the 16x16 level exports its maps (guidance)
  for (const bool savedp : {false, true}) {
    attention(256, 256, 32, 4, true, savedp);  // self 256^2, d 8
    attention(256, 77, 32, 4, true, savedp);   // cross 256 x 77, d 8
    attention(64, 64, 48, 4, false, savedp);   // self 64^2, d 12
    attention(16, 16, 64, 4, false, savedp);   // self 16^2 (mid block), d 16
  }
  smoothing(75);
  return true;
}();

}  // namespace

int main(int argc, char** argv) {
  return grasprt::bench::kernel_bench_main(argc, argv);
}
