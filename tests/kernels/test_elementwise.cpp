// Harness cases for add/mul (broadcasting), scale, softmax and reductions.
#include <gtest/gtest.h>

#include <cstring>

#include "kernels/elementwise.hpp"
#include "kernels/reduce.hpp"
#include "kernels/softmax.hpp"
#include "tests/common/op_harness.hpp"

namespace grasprt::testing {
namespace {

using kernels::BinaryOp;
using kernels::KernelPath;

std::string dims(const Shape& s) {
  std::string l;
  for (int i = 0; i < s.rank(); ++i) l += (i ? "x" : "") + std::to_string(s[i]);
  return l.empty() ? "scalar" : l;
}

std::vector<OpCase> binary_cases(BinaryOp op) {
  const std::vector<std::pair<Shape, Shape>> pairs = {{{7, 5}, {7, 5}},
                                                      {{2, 320, 8, 8}, {2, 320, 1, 1}},
                                                      {{2, 77, 64}, {64}},
                                                      {{3, 1, 5}, {1, 4, 1}},
                                                      {{1}, {6, 3}},
                                                      {{4, 33}, {4, 1}},
                                                      {{1, 2, 3, 4, 5}, {2, 1, 4, 1}},
                                                      {{100000}, {100000}},
                                                      // few rows: the VJP's column chunks
                                                      {{2, 3, 256}, {256}}};
  std::vector<OpCase> v;
  uint64_t seed = op == BinaryOp::kAdd ? 4000 : 4500;
  for (const auto& [a, b] : pairs) {
    OpCase c;
    c.op = op == BinaryOp::kAdd ? "add" : "mul";
    c.label = dims(a) + "_" + dims(b);
    c.inputs = {case_input(a, ++seed), case_input(b, ++seed)};
    c.output_shapes = {kernels::broadcast_shape(a, b).value()};
    c.seed = seed;
    c.forward = [op](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::binary(op, in[0], in[1], out[0], p);
    };
    c.vjp = [op](std::span<const Tensor> in, std::span<const Tensor>, std::span<const Tensor> cot,
                 std::span<Tensor> g, KernelPath p) {
      return kernels::binary_vjp(op, in[0], in[1], cot[0], &g[0], &g[1], p);
    };
    v.push_back(std::move(c));
  }
  return v;
}
GRASPRT_OP_CASES(add_cases) {
  return binary_cases(BinaryOp::kAdd);
}
GRASPRT_OP_CASES(mul_cases) {
  return binary_cases(BinaryOp::kMul);
}

GRASPRT_OP_CASES(scale_cases) {
  OpCase c;
  c.op = "scale";
  c.label = "3x17";
  c.inputs = {case_input({3, 17}, 4900)};
  c.output_shapes = {{3, 17}};
  c.attrs = {{"s", -0.37}};
  c.forward = [](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
    return kernels::scale(in[0], -0.37, out[0], p);
  };
  c.vjp = [](std::span<const Tensor>, std::span<const Tensor>, std::span<const Tensor> cot,
             std::span<Tensor> g, KernelPath p) { return kernels::scale(cot[0], -0.37, g[0], p); };
  return {c};
}

GRASPRT_OP_CASES(softmax_cases) {
  std::vector<OpCase> v;
  uint64_t seed = 5000;
  const std::vector<std::pair<Shape, double>> cs = {
      {{1}, 1.0},
      {{3, 7}, 1.0},
      {{4, 16}, 1.0},
      {{2, 17}, 1.0},
      {{256, 77}, 1.0},
      {{256, 75}, 100.0},
      {{2, 8, 33}, 0.125},
      // register-resident row paths: 15 lanes, odd row counts (pairs + one),
      // the largest paired register row (128), single register rows (129,
      // 256) and the first row of the three-pass path (257)
      {{5, 15}, 1.0},
      {{7, 77}, 1.0},
      {{3, 128}, 1.0},
      {{3, 129}, 1.0},
      {{2, 256}, 1.0},
      {{2, 257}, 1.0}};
  for (const auto& [s, sc] : cs) {
    OpCase c;
    c.op = "softmax";
    c.label = dims(s) + (sc == 1.0 ? "" : "_scaled");
    // A&E's token softmax sees mean attention probabilities in [0, 1]
    c.inputs = {case_input(s, ++seed, sc == 100.0 ? 0.02f : 2.0f)};
    c.output_shapes = {s};
    c.seed = seed;
    c.attrs = {{"scale", sc}};
    c.forward = [sc](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::softmax(in[0], sc, out[0], p);
    };
    c.vjp = [sc](std::span<const Tensor>, std::span<const Tensor> out, std::span<const Tensor> cot,
                 std::span<Tensor> g,
                 KernelPath p) { return kernels::softmax_vjp(out[0], sc, cot[0], g[0], p); };
    v.push_back(std::move(c));
  }
  return v;
}

std::vector<OpCase> reduce_cases(kernels::ReduceOp op) {
  std::vector<OpCase> v;
  uint64_t seed = op == kernels::ReduceOp::kSum ? 5500 : 5600;
  const std::vector<std::pair<Shape, int>> cs = {{{7}, 0},       {{3, 5}, 1},       {{3, 5}, 0},
                                                 {{75, 256}, 1}, {{2, 3, 4, 5}, 2}, {{1, 1}, -1}};
  for (const auto& [s, ax] : cs) {
    OpCase c;
    c.op = op == kernels::ReduceOp::kSum ? "reduce_sum" : "reduce_max";
    c.label = dims(s) + "_axis" + std::to_string(ax < 0 ? ax + s.rank() : ax);
    c.inputs = {case_input(s, ++seed)};
    const Shape ys = kernels::reduced_shape(s, ax).value();
    c.output_shapes = {ys};
    c.seed = seed;
    std::vector<int64_t> os(ys.data(), ys.data() + ys.rank());
    c.attrs = {{"axis", ax}, {"out_shape", os}};
    c.forward = [op, ax](std::span<const Tensor> in, std::span<Tensor> out, KernelPath p) {
      return kernels::reduce(op, in[0], ax, out[0], p);
    };
    c.vjp = [op, ax](std::span<const Tensor> in, std::span<const Tensor> out,
                     std::span<const Tensor> cot, std::span<Tensor> g, KernelPath p) {
      return kernels::reduce_vjp(op, in[0], ax, out[0], cot[0], g[0], p);
    };
    v.push_back(std::move(c));
  }
  return v;
}
GRASPRT_OP_CASES(reduce_sum_cases) {
  return reduce_cases(kernels::ReduceOp::kSum);
}
GRASPRT_OP_CASES(reduce_max_cases) {
  return reduce_cases(kernels::ReduceOp::kMax);
}

TEST(Elementwise, RejectsShapesThatDoNotBroadcast) {
  Tensor a = case_input({3, 4}, 1), b = case_input({5}, 2), o = case_input({3, 4}, 3);
  const Status st = kernels::binary(BinaryOp::kAdd, a, b, o);
  EXPECT_EQ(st.code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(st.message().find("do not broadcast (dim 1: 4 vs 5)"), std::string::npos)
      << st.message();
}

TEST(Elementwise, RejectsWrongOutputShape) {
  Tensor a = case_input({3, 4}, 1), b = case_input({4}, 2), o = case_input({4, 3}, 3);
  EXPECT_EQ(kernels::binary(BinaryOp::kMul, a, b, o).code(), ErrorCode::kShapeMismatch);
}

// Outputs of >= 16 MiB take the non-temporal-store spans (and the add
// VJP's streamed copy): on every fast path they must give the bits of the
// plain-store path, i.e. of the same op on each half of the channels (8 MiB
// each); a row length (251^2) that is not a multiple of the vector makes
// rows start off the 64-byte alignment.
Tensor channels(const Tensor& t, int64_t c0, int64_t nc) {
  return t.narrow(1, c0, nc).value();
}

TEST(Elementwise, StreamedLargeOutputsGiveThePlainStoreBits) {
  KernelPath fast[3];
  const int nfast = kernels::available_fast_paths(fast);
  const Shape s{1, 67, 251, 251};
  Tensor a = tiled_input(s, 41), b = tiled_input({1, 67, 1, 1}, 42), a2 = tiled_input(s, 43);
  Tensor big = Tensor::empty(s, DType::kF32).value(), part = Tensor::empty(s, DType::kF32).value();
  const std::pair<int64_t, int64_t> halves[2] = {{0, 33}, {33, 34}};
  for (int i = 0; i < nfast; ++i) {
    for (BinaryOp op : {BinaryOp::kAdd, BinaryOp::kMul}) {
      for (const Tensor* bb : {&b, &a2}) {
        for (bool swap : {false, true}) {  // the broadcast operand first, too
          const Tensor& l = swap ? *bb : a;
          const Tensor& r = swap ? a : *bb;
          ASSERT_TRUE(kernels::binary(op, l, r, big, fast[i]).is_ok());
          for (auto [c0, nc] : halves) {
            Tensor o = channels(part, c0, nc);
            ASSERT_TRUE(
                kernels::binary(op, channels(l, c0, nc), channels(r, c0, nc), o, fast[i]).is_ok());
          }
          EXPECT_EQ(rel_l2_any(big, part), 0.0) << "path " << i << " swap " << swap;
        }
      }
    }
    Tensor db0 = Tensor::empty(b.shape(), DType::kF32).value();
    Tensor db1 = Tensor::empty(b.shape(), DType::kF32).value();
    ASSERT_TRUE(kernels::binary_vjp(BinaryOp::kAdd, a, b, a2, &big, &db0, fast[i]).is_ok());
    for (auto [c0, nc] : halves) {
      Tensor o = channels(part, c0, nc), dbo = channels(db1, c0, nc);
      ASSERT_TRUE(kernels::binary_vjp(BinaryOp::kAdd, channels(a, c0, nc), channels(b, c0, nc),
                                      channels(a2, c0, nc), &o, &dbo, fast[i])
                      .is_ok());
    }
    EXPECT_EQ(rel_l2_any(big, part), 0.0) << "path " << i;
    EXPECT_EQ(rel_l2_any(db0, db1), 0.0) << "path " << i;
    EXPECT_EQ(rel_l2_any(big, a2), 0.0) << "path " << i;  // da = dout
    // the fused copy + sum gives the separate reduction's bits (db alone)
    ASSERT_TRUE(kernels::binary_vjp(BinaryOp::kAdd, a, b, a2, nullptr, &db1, fast[i]).is_ok());
    EXPECT_EQ(rel_l2_any(db0, db1), 0.0) << "path " << i;
    // and so does the swapped order (the broadcast operand first)
    ASSERT_TRUE(kernels::binary_vjp(BinaryOp::kAdd, b, a, a2, &db1, &part, fast[i]).is_ok());
    EXPECT_EQ(rel_l2_any(db0, db1), 0.0) << "path " << i;
    EXPECT_EQ(rel_l2_any(part, a2), 0.0) << "path " << i;
  }
}

// For add, a gradient whose operand has the output's shape may share dout's
// storage (the identity VJP, nothing copied); any other aliasing is refused.
TEST(Elementwise, AddVjpMayAliasDoutOnlyForTheIdentity) {
  Tensor a = case_input({2, 5, 3, 3}, 51), b = case_input({1, 5, 1, 1}, 52);
  Tensor dout = case_input({2, 5, 3, 3}, 53);
  Tensor before = Tensor::empty(dout.shape(), DType::kF32).value();
  std::memcpy(before.data<float>(), dout.data<float>(), 90 * sizeof(float));
  Tensor db0 = Tensor::empty(b.shape(), DType::kF32).value();
  Tensor db1 = Tensor::empty(b.shape(), DType::kF32).value();
  Tensor da0 = Tensor::empty(a.shape(), DType::kF32).value();
  for (KernelPath p : {KernelPath::kReference, KernelPath::kBest}) {
    ASSERT_TRUE(kernels::binary_vjp(BinaryOp::kAdd, a, b, dout, &da0, &db0, p).is_ok());
    Tensor da = dout;  // a view of dout's storage
    ASSERT_TRUE(kernels::binary_vjp(BinaryOp::kAdd, a, b, dout, &da, &db1, p).is_ok());
    EXPECT_EQ(rel_l2_any(dout, before), 0.0);  // dout untouched, da == dout
    EXPECT_EQ(rel_l2_any(da, da0), 0.0);
    EXPECT_EQ(rel_l2_any(db1, db0), 0.0);
  }
  // db aliasing dout needs a reduction: refused, naming the tensor
  Tensor dview = Tensor::borrow(dout.data<float>(), b.shape(), DType::kF32);
  Status st = kernels::binary_vjp(BinaryOp::kAdd, a, b, dout, nullptr, &dview);
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("'db' may alias 'dout' only for add"), std::string::npos)
      << st.message();
  // mul: da = dout * b is not the identity
  Tensor b2 = case_input(a.shape(), 54), da = dout;
  st = kernels::binary_vjp(BinaryOp::kMul, a, b2, dout, &da, nullptr);
  EXPECT_EQ(st.code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(st.message().find("'da' may alias 'dout'"), std::string::npos) << st.message();
  EXPECT_EQ(rel_l2_any(dout, before), 0.0);  // nothing written on error
}

TEST(Reduce, RejectsAxisOutOfRange) {
  Tensor x = case_input({3, 4}, 1), y = case_input({3}, 2);
  const Status st = kernels::reduce(kernels::ReduceOp::kMax, x, 2, y);
  EXPECT_EQ(st.code(), ErrorCode::kOutOfRange);
}

TEST(Softmax, RowsSumToOne) {
  Tensor x = case_input({5, 77}, 9, 4.0f), y = case_input({5, 77}, 10);
  ASSERT_TRUE(kernels::softmax(x, 1.0, y).is_ok());
  for (int r = 0; r < 5; ++r) {
    double s = 0;
    for (int i = 0; i < 77; ++i) s += y.data<float>()[r * 77 + i];
    EXPECT_NEAR(s, 1.0, 1e-6);
  }
}

}  // namespace
}  // namespace grasprt::testing
