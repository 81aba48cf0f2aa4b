// The tape's worked example: a small network of layer norm, self- and
// cross-attention (with exported probability maps), group norm + SiLU,
// broadcasting mul/add, softmax, Gaussian smoothing and max/sum reductions,
// differentiated w.r.t. its input x and checked against torch.autograd
// (f32 fast paths) and central finite differences (f64 reference paths);
// plus the tape's memory and pruning contracts.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <deque>
#include <vector>

#include "engine/npy.hpp"
#include "engine/tape.hpp"
#include "kernels/autodiff.hpp"
#include "tests/common/op_harness.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt::testing {
namespace {

using kernels::KernelPath;
namespace ad = kernels::ad;

constexpr int64_t L = 16, C = 24, LK = 5;

struct Net {
  Tensor x, g1, b1, gg, gb, w, ctx_k, ctx_v, c1;
  std::deque<Tensor> bufs;  // forward outputs, reused across passes
  size_t next = 0;
  DType dt = DType::kF32;

  explicit Net(DType dtype) : dt(dtype) {
    auto in = [&](const Shape& s, uint64_t seed, float scale = 1.0f) {
      return case_input(s, seed, scale).to(dt).value();
    };
    x = in({1, L, C}, 1);
    g1 = in({C}, 2);
    b1 = in({C}, 3);
    gg = in({L}, 4);
    gb = in({L}, 5);
    w = in({C}, 6);
    ctx_k = in({1, LK, C}, 7);
    ctx_v = in({1, LK, C}, 8);
    c1 = in({1, L, C}, 9);
  }
  Tensor buf(const Shape& s) {
    if (next == bufs.size()) bufs.push_back(Tensor::empty(s, dt).value());
    return bufs[next++];
  }
  // One pass; returns the loss Var.
  Result<Var> forward(Tape& tape, const Var& xv, KernelPath p) {
    next = 0;
    const kernels::GaussianSmoothParams sm{3, 0.5, true};
    GRASPRT_ASSIGN_OR_RETURN(Var h1, ad::layer_norm(tape, xv, g1, b1, 1e-5, buf({1, L, C}), p));
    GRASPRT_ASSIGN_OR_RETURN(
        auto a1, ad::attention(tape, h1, h1, h1, {2, 0, false}, buf({1, L, C}), buf({1, L, L}), p));
    GRASPRT_ASSIGN_OR_RETURN(
        Var r1, ad::binary(tape, kernels::BinaryOp::kAdd, xv, a1.out, buf({1, L, C}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var gn,
                             ad::group_norm(tape, r1, gg, gb, {4, 1e-5, true}, buf({1, L, C}), p));
    GRASPRT_ASSIGN_OR_RETURN(
        Var m, ad::binary(tape, kernels::BinaryOp::kMul, gn, Var::constant(w), buf({1, L, C}), p));
    GRASPRT_ASSIGN_OR_RETURN(
        auto a2, ad::attention(tape, m, Var::constant(ctx_k), Var::constant(ctx_v), {2, 0, false},
                               buf({1, L, C}), buf({1, L, LK}), p));
    GRASPRT_ASSIGN_OR_RETURN(
        Var r2, ad::binary(tape, kernels::BinaryOp::kAdd, m, a2.out, buf({1, L, C}), p));
    GRASPRT_ASSIGN_OR_RETURN(
        Var t, ad::binary(tape, kernels::BinaryOp::kMul, r2, Var::constant(c1), buf({1, L, C}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var tf, ad::reshape(tape, t, {L * C}));
    GRASPRT_ASSIGN_OR_RETURN(Var s1, ad::reduce(tape, kernels::ReduceOp::kSum, tf, 0, buf({1}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var sx, ad::softmax(tape, a2.probs, 100.0, buf({1, L, LK}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var g2, ad::gaussian_smooth(tape, sx, sm, buf({1, L, LK}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var m2,
                             ad::reduce(tape, kernels::ReduceOp::kMax, g2, 2, buf({1, L}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var m2f, ad::reshape(tape, m2, {L}));
    GRASPRT_ASSIGN_OR_RETURN(Var s2,
                             ad::reduce(tape, kernels::ReduceOp::kSum, m2f, 0, buf({1}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var g3, ad::gaussian_smooth(tape, a1.probs, sm, buf({1, L, L}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var m3,
                             ad::reduce(tape, kernels::ReduceOp::kMax, g3, 2, buf({1, L}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var m3f, ad::reshape(tape, m3, {L}));
    GRASPRT_ASSIGN_OR_RETURN(Var s3,
                             ad::reduce(tape, kernels::ReduceOp::kSum, m3f, 0, buf({1}), p));
    GRASPRT_ASSIGN_OR_RETURN(Var s12,
                             ad::binary(tape, kernels::BinaryOp::kAdd, s1, s2, buf({1}), p));
    return ad::binary(tape, kernels::BinaryOp::kAdd, s12, s3, buf({1}), p);
  }
  // loss and d loss / dx for input x0 (a pass of its own).
  Status grad(Tape& tape, const Tensor& x0, KernelPath p, double* loss, Tensor& gx) {
    tape.begin();
    const Var xv = tape.input(x0);
    GRASPRT_ASSIGN_OR_RETURN(Var l, forward(tape, xv, p));
    *loss = element(l.value, 0);
    return tape.backward(l, {&xv, 1}, {&gx, 1});
  }
};

TEST(Tape, ExampleNetworkGradientMatchesTorchAutograd) {
  ASSERT_TRUE(have_torch()) << "PyTorch is required (" GRASPRT_PYTHON ")";
  Net net(DType::kF32);
  Tape tape;
  Tensor gx = Tensor::empty(net.x.shape(), DType::kF32).value();
  double loss = 0;
  ASSERT_TRUE(net.grad(tape, net.x, KernelPath::kBest, &loss, gx).is_ok());
  const std::string dir = temp_dir();
  const std::pair<const char*, const Tensor*> files[] = {
      {"x", &net.x}, {"g1", &net.g1},       {"b1", &net.b1},       {"gg", &net.gg}, {"gb", &net.gb},
      {"w", &net.w}, {"ctx_k", &net.ctx_k}, {"ctx_v", &net.ctx_v}, {"c1", &net.c1}};
  for (const auto& [name, t] : files) ASSERT_TRUE(write_npy(dir + "/" + name + ".npy", *t).is_ok());
  std::string out;
  ASSERT_EQ(run_python("tests/kernels/tape_ref.py", {dir}, &out), 0) << out;
  const Tensor tl = read_npy(dir + "/loss.npy").value(), tg = read_npy(dir + "/grad_x.npy").value();
  EXPECT_NEAR(loss, element(tl, 0), 1e-5 * std::abs(element(tl, 0)));
  const double e = rel_l2_any(gx, tg);
  std::printf("tape example: loss %.9g (torch %.9g), grad rel L2 vs torch.autograd %.3e\n", loss,
              element(tl, 0), e);
  EXPECT_LE(e, kF32Tol);
  // and the reference path in f32 agrees with the fast one
  Tensor gr = Tensor::empty(net.x.shape(), DType::kF32).value();
  ASSERT_TRUE(net.grad(tape, net.x, KernelPath::kReference, &loss, gr).is_ok());
  EXPECT_LE(rel_l2_any(gx, gr), kF32Tol);
}

TEST(Tape, ExampleNetworkGradientMatchesFiniteDifferencesInF64) {
  Net net(DType::kF64);
  Tape tape;
  Tensor gx = Tensor::empty(net.x.shape(), DType::kF64).value();
  double loss = 0;
  ASSERT_TRUE(net.grad(tape, net.x, KernelPath::kReference, &loss, gx).is_ok());
  for (uint64_t dir = 0; dir < 2; ++dir) {
    const Tensor v = case_input(net.x.shape(), 100 + dir).to(DType::kF64).value();
    Tensor xp = net.x.clone().value(), xm = net.x.clone().value();
    const double h = 1e-6;
    for (int64_t i = 0; i < xp.numel(); ++i) {
      xp.data<double>()[i] += h * v.data<double>()[i];
      xm.data<double>()[i] -= h * v.data<double>()[i];
    }
    double lp = 0, lm = 0;
    Tensor scratch = Tensor::empty(net.x.shape(), DType::kF64).value();
    ASSERT_TRUE(net.grad(tape, xp, KernelPath::kReference, &lp, scratch).is_ok());
    ASSERT_TRUE(net.grad(tape, xm, KernelPath::kReference, &lm, scratch).is_ok());
    double an = 0, gn = 0;
    for (int64_t i = 0; i < gx.numel(); ++i) {
      an += gx.data<double>()[i] * v.data<double>()[i];
      gn += gx.data<double>()[i] * gx.data<double>()[i];
    }
    const double fd = (lp - lm) / (2 * h);
    const double e = std::abs(fd - an) / std::max(std::abs(an), std::sqrt(gn));
    std::printf("tape example f64: directional derivative %.12g vs central FD %.12g (rel %.3e)\n",
                an, fd, e);
    EXPECT_LE(e, kFiniteDiffTol) << "fd " << fd << " analytic " << an;
  }
}

TEST(Tape, NoAllocationAfterWarmUpAndDeterministic) {
  Net net(DType::kF32);
  Tape tape;
  Tensor g1 = Tensor::empty(net.x.shape(), DType::kF32).value(),
         g2 = Tensor::empty(net.x.shape(), DType::kF32).value();
  double loss = 0;
  ASSERT_TRUE(net.grad(tape, net.x, KernelPath::kBest, &loss, g1).is_ok());
  ASSERT_TRUE(
      net.grad(tape, net.x, KernelPath::kBest, &loss, g1).is_ok());  // warm-up: arena consolidated
  const int64_t allocs = tape.allocations();
  const size_t saved = tape.saved_bytes();
  for (int i = 0; i < 3; ++i)
    ASSERT_TRUE(net.grad(tape, net.x, KernelPath::kBest, &loss, g2).is_ok());
  EXPECT_EQ(tape.allocations(), allocs);
  EXPECT_EQ(tape.saved_bytes(), saved);
  EXPECT_GT(tape.grad_workspace_bytes(), 0u);
  EXPECT_EQ(std::memcmp(g1.raw(), g2.raw(), g1.nbytes()), 0);
}

TEST(Tape, AttentionKeepsNoLxLProbabilitiesForLongSequences) {
  // Above kAttentionSavedProbsMaxKeys keys the tape keeps the O(L) policy.
  const int64_t l = kernels::kAttentionSavedProbsMaxKeys + 76, c = 16;
  Tape tape;
  tape.begin();
  const Var q = tape.input(case_input({1, l, c}, 1));
  Tensor o = Tensor::empty({1, l, c}, DType::kF32).value();
  ASSERT_TRUE(ad::attention(tape, q, q, q, {1, 0, false}, o, Tensor()).is_ok());
  // q, k, v, out copies and lse: about 4 L C + L floats, not L^2
  EXPECT_LE(tape.saved_bytes(), static_cast<size_t>(4 * l * c + l) * 4 + 5 * 64);
  EXPECT_LT(tape.saved_bytes(), static_cast<size_t>(l * l) * 4 / 4);
}

TEST(Tape, AttentionSavesProbabilitiesForShortSequencesAndGradientsAgree) {
  // Short key sequences save P for the VJP (no S recompute); the gradients
  // equal those of the VJP that recomputes P.
  const int64_t l = 200, c = 16, heads = 2;
  const kernels::AttentionParams p{heads, 0, false};
  const Tensor x = case_input({1, l, c}, 7), dy = case_input({1, l, c}, 8);
  Tape tape;
  tape.begin();
  const Var q = tape.input(x);
  Tensor o = Tensor::empty({1, l, c}, DType::kF32).value();
  const auto r = ad::attention(tape, q, q, q, p, o, Tensor());
  ASSERT_TRUE(r.is_ok());
  const Shape ps = kernels::attention_saved_probs_shape(x.shape(), x.shape(), p);
  EXPECT_GE(tape.saved_bytes(), static_cast<size_t>(ps.numel()) * 4);
  Tensor s = Tensor::empty({1}, DType::kF32).value();
  Tensor prod = Tensor::empty({1, l, c}, DType::kF32).value();
  const Var w =
      ad::binary(tape, kernels::BinaryOp::kMul, r.value().out, Var::constant(dy), prod).value();
  const Var flat = ad::reshape(tape, w, Shape{l * c}).value();
  const Var loss = ad::reduce(tape, kernels::ReduceOp::kSum, flat, 0, s).value();
  Tensor g = Tensor::empty({1, l, c}, DType::kF32).value();
  const Var wrt[] = {q};
  Tensor grads[] = {g};
  ASSERT_TRUE(tape.backward(loss, wrt, grads).is_ok());
  // The same gradient from the recomputing VJP: dq + dk + dv of attention(x, x, x).
  Tensor lse = Tensor::empty({1, heads, l}, DType::kF32).value();
  Tensor o2 = Tensor::empty({1, l, c}, DType::kF32).value();
  ASSERT_TRUE(kernels::attention(x, x, x, p, o2, &lse, nullptr).is_ok());
  Tensor dq = Tensor::empty({1, l, c}, DType::kF32).value();
  Tensor dk = Tensor::empty({1, l, c}, DType::kF32).value();
  Tensor dv = Tensor::empty({1, l, c}, DType::kF32).value();
  ASSERT_TRUE(
      kernels::attention_vjp(x, x, x, o2, lse, p, dy, Tensor(), Tensor(), {&dq, &dk, &dv}).is_ok());
  Tensor want = Tensor::empty({1, l, c}, DType::kF32).value();
  for (int64_t i = 0; i < l * c; ++i)
    want.data<float>()[i] = dq.data<float>()[i] + dk.data<float>()[i] + dv.data<float>()[i];
  EXPECT_LE(rel_l2(g, want), 1e-5);
}

TEST(Tape, ConstantOnlyOpsAreNotRecordedAndUnusedInputsGetZero) {
  Tape tape;
  tape.begin();
  const Var used = tape.input(case_input({8}, 1));
  const Var unused = tape.input(case_input({8}, 2));
  Tensor a = Tensor::empty({8}, DType::kF32).value(), s = Tensor::empty({1}, DType::kF32).value();
  ASSERT_TRUE(ad::activation(tape, kernels::Activation::kSilu, Var::constant(case_input({8}, 3)), a)
                  .is_ok());
  EXPECT_EQ(tape.nodes(), 0u);
  Tensor b = Tensor::empty({8}, DType::kF32).value();
  const Var y = ad::activation(tape, kernels::Activation::kSilu, used, b).value();
  const Var l = ad::reduce(tape, kernels::ReduceOp::kSum, y, 0, s).value();
  EXPECT_EQ(tape.nodes(), 2u);
  Tensor gu = case_input({8}, 4), gn = case_input({8}, 5);
  const Var wrt[] = {used, unused};
  Tensor grads[] = {gu, gn};
  ASSERT_TRUE(tape.backward(l, wrt, grads).is_ok());
  for (int i = 0; i < 8; ++i) EXPECT_EQ(gn.data<float>()[i], 0.0f);
  // d sum(silu(x)) / dx = silu'(x)
  Tensor ref = Tensor::empty({8}, DType::kF32).value(),
         ones = Tensor::empty({8}, DType::kF32).value();
  for (int i = 0; i < 8; ++i) ones.data<float>()[i] = 1;
  ASSERT_TRUE(kernels::activation_vjp(kernels::Activation::kSilu, used.value, ones, ref).is_ok());
  EXPECT_LE(rel_l2_any(gu, ref), 1e-7);
}

TEST(Tape, GradientOfAnIntermediateSurvivesLaterSteps) {
  // z = silu(x); w = gelu(z); u = quick_gelu(w); l = sum(u): ask for d l / d z
  // (an intermediate) together with d l / d x; z's buffer must not be reused.
  Tape tape;
  tape.begin();
  const Var x = tape.input(case_input({64}, 1));
  Tensor b1 = Tensor::empty({64}, DType::kF32).value(),
         b2 = Tensor::empty({64}, DType::kF32).value(),
         b3 = Tensor::empty({64}, DType::kF32).value(),
         b4 = Tensor::empty({1}, DType::kF32).value();
  const Var z = ad::activation(tape, kernels::Activation::kSilu, x, b1).value();
  const Var w = ad::activation(tape, kernels::Activation::kGelu, z, b2).value();
  const Var u = ad::activation(tape, kernels::Activation::kQuickGelu, w, b3).value();
  const Var l = ad::reduce(tape, kernels::ReduceOp::kSum, u, 0, b4).value();
  Tensor gz = Tensor::empty({64}, DType::kF32).value(),
         gx = Tensor::empty({64}, DType::kF32).value();
  const Var wrt[] = {z, x};
  Tensor grads[] = {gz, gx};
  ASSERT_TRUE(tape.backward(l, wrt, grads).is_ok());
  // by hand: gz = gelu'(z) * qgelu'(w); gx = gz * silu'(x)
  Tensor ones = Tensor::empty({64}, DType::kF32).value(),
         t1 = Tensor::empty({64}, DType::kF32).value(),
         t2 = Tensor::empty({64}, DType::kF32).value(),
         t3 = Tensor::empty({64}, DType::kF32).value();
  for (int i = 0; i < 64; ++i) ones.data<float>()[i] = 1;
  ASSERT_TRUE(kernels::activation_vjp(kernels::Activation::kQuickGelu, w.value, ones, t1).is_ok());
  ASSERT_TRUE(kernels::activation_vjp(kernels::Activation::kGelu, z.value, t1, t2).is_ok());
  ASSERT_TRUE(kernels::activation_vjp(kernels::Activation::kSilu, x.value, t2, t3).is_ok());
  EXPECT_LE(rel_l2_any(gz, t2), 1e-7);
  EXPECT_LE(rel_l2_any(gx, t3), 1e-7);
}

// Residual adds: an input whose last consumer is an add takes the add's
// output gradient buffer (Tape::set_share_identity_grads). Covered: the
// operand that may share is not operand 0 (x is used again later), an add of
// a var with itself, a chain of shared buffers, a broadcast operand (never
// shared), and an intermediate asked for as an input (its buffer is not
// given away). Gradients: the bits of the copying tape, and the hand-derived
// formula in f64.
struct ResidualPass {
  Tensor gx, gt;
};
ResidualPass residual_pass(bool share, bool want_t, const Tensor& x0, const Tensor& c,
                           const Tensor& bias) {
  const Shape s = x0.shape();
  Tape tape;
  tape.set_share_identity_grads(share);
  std::vector<Tensor> b;
  for (int i = 0; i < 6; ++i) b.push_back(Tensor::empty(s, DType::kF32).value());
  Tensor l1 = Tensor::empty({1}, DType::kF32).value();
  ResidualPass out;
  out.gx = Tensor::empty(s, DType::kF32).value();
  out.gt = Tensor::empty(s, DType::kF32).value();
  for (int pass = 0; pass < 2; ++pass) {  // the second pass reuses the cached plan
    tape.begin();
    const Var x = tape.input(x0);
    const Var h = ad::activation(tape, kernels::Activation::kGelu, x, b[0]).value();
    const Var r = ad::binary(tape, kernels::BinaryOp::kAdd, x, h, b[1]).value();
    const Var q = ad::binary(tape, kernels::BinaryOp::kMul, r, Var::constant(c), b[2]).value();
    const Var t = ad::binary(tape, kernels::BinaryOp::kAdd, q, q, b[3]).value();
    const Var u = ad::binary(tape, kernels::BinaryOp::kAdd, t, Var::constant(bias), b[4]).value();
    const Var m = ad::binary(tape, kernels::BinaryOp::kMul, u, x, b[5]).value();
    const Var mf = ad::reshape(tape, m, {s.numel()}).value();
    const Var l = ad::reduce(tape, kernels::ReduceOp::kSum, mf, 0, l1).value();
    const Var wrt[] = {x, t};
    Tensor grads[] = {out.gx, out.gt};
    const Status st = tape.backward(l, {wrt, want_t ? 2u : 1u}, {grads, want_t ? 2u : 1u});
    EXPECT_TRUE(st.is_ok()) << st.to_string();
  }
  return out;
}

TEST(Tape, ResidualAddSharesTheOutputGradientBufferWithSameBits) {
  const Shape s{4, 37};
  const Tensor x0 = case_input(s, 21), c = case_input(s, 22), bias = case_input({37}, 23);
  for (const bool want_t : {false, true}) {
    const ResidualPass shared = residual_pass(true, want_t, x0, c, bias);
    const ResidualPass copied = residual_pass(false, want_t, x0, c, bias);
    EXPECT_EQ(std::memcmp(shared.gx.raw(), copied.gx.raw(), shared.gx.nbytes()), 0) << want_t;
    if (want_t) {
      EXPECT_EQ(std::memcmp(shared.gt.raw(), copied.gt.raw(), shared.gt.nbytes()), 0);
    }
    // l = sum(u x), u = 2 c (x + gelu x) + bias: dl/dx = u + x 2 c (1 + gelu' x), dl/dt = x
    double num = 0, den = 0, num_t = 0;
    for (int64_t i = 0; i < s.numel(); ++i) {
      const double xv = x0.data<float>()[i], cv = c.data<float>()[i];
      const double bv = bias.data<float>()[i % 37];
      const double cdf = 0.5 * (1 + std::erf(xv / std::sqrt(2.0)));
      const double pdf = std::exp(-0.5 * xv * xv) / std::sqrt(2 * M_PI);
      const double u = 2 * cv * (xv + xv * cdf) + bv;
      const double want = u + xv * 2 * cv * (1 + cdf + xv * pdf);
      num += (shared.gx.data<float>()[i] - want) * (shared.gx.data<float>()[i] - want);
      den += want * want;
      if (want_t) num_t += std::pow(shared.gt.data<float>()[i] - xv, 2);
    }
    EXPECT_LE(std::sqrt(num / den), 1e-6) << want_t;
    EXPECT_EQ(num_t, 0.0) << want_t;  // dl/dt = x exactly (a copy of x through the mul's VJP)
  }
}

// An identity node whose VJP checks whether the tape shared the buffers
// (param 0: 1 if it must have); it copies dout otherwise.
Status ident_bwd(BackwardContext& c) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor dx, c.grad_input(0));
  const bool shared = dx.raw() == c.grad_output(0).raw();
  if (shared != (c.param(0) != 0))
    return make_error(ErrorCode::kInternal, shared ? "shared, not expected" : "not shared");
  return shared ? Status::ok() : dx.copy_from(c.grad_output(0));
}
Var ident(Tape& tape, const Var& x, Tensor out, bool expect_shared) {
  EXPECT_TRUE(out.copy_from(x.value).is_ok());
  Var y = Var::constant(out);
  TapeNode* n = tape.record("ident", ident_bwd, {&x}, {&y});
  n->identity_grad_inputs = 1;
  n->params[0] = expect_shared ? 1 : 0;
  return y;
}

TEST(Tape, IdentityGradientIsSharedOnlyFromTheLastConsumer) {
  const Shape s{40};
  auto buf = [&] { return Tensor::empty(s, DType::kF32).value(); };
  Tensor l1 = Tensor::empty({1}, DType::kF32).value(), gx = buf(), gy = buf();
  for (const bool share : {true, false}) {
    Tape tape;
    tape.set_share_identity_grads(share);
    // x's last consumer is ident: shared (when on); dl/dx = 1
    tape.begin();
    Var x = tape.input(case_input(s, 1));
    Var y = ident(tape, x, buf(), share);
    Var l = ad::reduce(tape, kernels::ReduceOp::kSum, y, 0, l1).value();
    Status st = tape.backward(l, {&x, 1}, {&gx, 1});
    ASSERT_TRUE(st.is_ok()) << st.to_string();
    for (int64_t i = 0; i < s.numel(); ++i) ASSERT_EQ(gx.data<float>()[i], 1.0f);
    // x is used again after ident (by gelu): ident is not its last consumer
    tape.begin();
    x = tape.input(case_input(s, 1));
    y = ident(tape, x, buf(), false);
    const Var z = ad::activation(tape, kernels::Activation::kGelu, x, buf()).value();
    const Var m = ad::binary(tape, kernels::BinaryOp::kMul, y, z, buf()).value();
    l = ad::reduce(tape, kernels::ReduceOp::kSum, m, 0, l1).value();
    st = tape.backward(l, {&x, 1}, {&gx, 1});
    ASSERT_TRUE(st.is_ok()) << st.to_string();
    // y asked for as well: its gradient must survive, so x gets a copy
    tape.begin();
    x = tape.input(case_input(s, 1));
    y = ident(tape, x, buf(), false);
    l = ad::reduce(tape, kernels::ReduceOp::kSum, y, 0, l1).value();
    const Var wrt[] = {x, y};
    Tensor grads[] = {gx, gy};
    st = tape.backward(l, wrt, grads);
    ASSERT_TRUE(st.is_ok()) << st.to_string();
    for (int64_t i = 0; i < s.numel(); ++i) ASSERT_EQ(gy.data<float>()[i], 1.0f);
  }
}

TEST(Tape, RejectsUntrackedInputsAndNonScalarLoss) {
  Tape tape;
  tape.begin();
  const Var x = tape.input(case_input({4}, 1));
  Tensor y = Tensor::empty({4}, DType::kF32).value();
  const Var out = ad::activation(tape, kernels::Activation::kGelu, x, y).value();
  Tensor g = Tensor::empty({4}, DType::kF32).value();
  Status st = tape.backward(out, {&x, 1}, {&g, 1});
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("must have one element"), std::string::npos) << st.message();
  const Var c = Var::constant(case_input({4}, 2));
  st = tape.backward(out, case_input({4}, 3), {&c, 1}, {&g, 1});
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("not on the tape"), std::string::npos) << st.message();
}

}  // namespace
}  // namespace grasprt::testing
