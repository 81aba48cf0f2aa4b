// The tape's borrowing mode (Tape::set_borrow_saves): saved tensors are
// views instead of arena copies, and the gradients are the same bits.
#include <gtest/gtest.h>

#include <cstring>

#include "kernels/autodiff.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt {
namespace {
namespace ad = kernels::ad;
using testing::random_tensor;

struct Pass {
  Tensor grad;
  size_t saved_bytes = 0;
};

// layer_norm -> gelu -> mul with itself -> softmax -> sum: every op that saves
// (x, y or the other operand) is on the path from x to the loss.
Pass run(bool borrow, const Tensor& x, const Tensor& gamma, const Tensor& beta) {
  Tape tape;
  tape.set_borrow_saves(borrow);
  tape.begin();
  const Shape s = x.shape();
  Tensor b1 = Tensor::empty(s, DType::kF32).value(), b2 = Tensor::empty(s, DType::kF32).value(),
         b3 = Tensor::empty(s, DType::kF32).value(), b4 = Tensor::empty(s, DType::kF32).value(),
         b6 = Tensor::empty(Shape{1}, DType::kF32).value();
  const Var xv = tape.input(x);
  Var h = ad::layer_norm(tape, xv, gamma, beta, 1e-5, b1).value();
  h = ad::activation(tape, kernels::Activation::kGelu, h, b2).value();
  h = ad::binary(tape, kernels::BinaryOp::kMul, h, h, b3).value();
  h = ad::softmax(tape, h, 1.0, b4).value();
  h = ad::reshape(tape, h, Shape{s.numel()}).value();
  const Var loss = ad::reduce(tape, kernels::ReduceOp::kMax, h, 0, b6).value();
  Pass p;
  p.saved_bytes = tape.saved_bytes();
  p.grad = Tensor::empty(s, DType::kF32).value();
  const Status st = tape.backward(loss, {&xv, 1}, {&p.grad, 1});
  EXPECT_TRUE(st.is_ok()) << st.to_string();
  return p;
}

TEST(TapeBorrow, SameGradientsWithoutCopies) {
  const Tensor x = random_tensor(Shape{6, 40}, 11);
  const Tensor gamma = random_tensor(Shape{40}, 12);
  const Tensor beta = random_tensor(Shape{40}, 13);
  const Pass copied = run(false, x, gamma, beta);
  const Pass borrowed = run(true, x, gamma, beta);
  EXPECT_EQ(std::memcmp(copied.grad.raw(), borrowed.grad.raw(), copied.grad.nbytes()), 0);
  // copies: layer_norm x, gelu x, mul a and b, softmax y, max x (+ its 1-element y)
  EXPECT_GE(copied.saved_bytes, 6 * x.nbytes());
  EXPECT_EQ(borrowed.saved_bytes, 0u);
  // the gradient is not trivially zero
  double n2 = 0;
  for (int64_t i = 0; i < x.numel(); ++i)
    n2 += double(borrowed.grad.data<float>()[i]) * borrowed.grad.data<float>()[i];
  EXPECT_GT(n2, 0.0);
}

TEST(TapeBorrow, ModeSurvivesBegin) {
  Tape tape;
  EXPECT_FALSE(tape.borrow_saves());
  tape.set_borrow_saves(true);
  tape.begin();
  EXPECT_TRUE(tape.borrow_saves());
}

}  // namespace
}  // namespace grasprt
