#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "engine/dtype.hpp"
#include "engine/tensor.hpp"
#include "tests/common/test_util.hpp"

namespace grasprt {
namespace {

TEST(Tensor, EmptyIsAlignedContiguousOwning) {
  Tensor t = Tensor::empty({2, 3, 5}, DType::kF32).value();
  EXPECT_EQ(reinterpret_cast<uintptr_t>(t.raw()) % kTensorAlignment, 0u);
  EXPECT_TRUE(t.is_contiguous());
  EXPECT_TRUE(t.owns_storage());
  EXPECT_EQ(t.stride(0), 15);
  EXPECT_EQ(t.stride(2), 1);
  EXPECT_EQ(t.nbytes(), 120u);
}

TEST(Tensor, OverflowingShapeIsRejected) {
  auto r = Tensor::empty({int64_t{1} << 40, int64_t{1} << 40}, DType::kF32);
  ASSERT_FALSE(r.is_ok());
  EXPECT_EQ(r.status().code(), ErrorCode::kOutOfRange);
}

TEST(Tensor, NarrowAndSelectAreViews) {
  Tensor t = testing::random_tensor({4, 6}, 1);
  Tensor n = t.narrow(1, 2, 3).value();
  EXPECT_FALSE(n.is_contiguous());
  EXPECT_EQ(n.data<float>(), t.data<float>() + 2);
  Tensor row = t.select(3).value();
  EXPECT_EQ(row.rank(), 1);
  EXPECT_EQ(row.data<float>(), t.data<float>() + 18);
  Tensor c = n.clone().value();
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 3; ++j)
      EXPECT_EQ(c.data<float>()[i * 3 + j], t.data<float>()[i * 6 + 2 + j]);
  EXPECT_EQ(t.narrow(1, 4, 3).status().code(), ErrorCode::kOutOfRange);
}

TEST(Tensor, PermuteThenCloneTransposes) {
  Tensor t = testing::random_tensor({3, 5}, 2);
  Tensor p = t.permute({1, 0}, 2).value();
  Tensor c = p.clone().value();
  for (int i = 0; i < 5; ++i)
    for (int j = 0; j < 3; ++j) EXPECT_EQ(c.data<float>()[i * 3 + j], t.data<float>()[j * 5 + i]);
  EXPECT_EQ(t.permute({0, 0}, 2).status().code(), ErrorCode::kInvalidArgument);
}

TEST(Tensor, ReshapeChecksCount) {
  Tensor t = testing::random_tensor({2, 6}, 3);
  EXPECT_EQ(t.reshape({3, 4}).value().dim(1), 4);
  EXPECT_EQ(t.reshape({5}).status().code(), ErrorCode::kShapeMismatch);
  EXPECT_EQ(t.narrow(1, 0, 3).value().reshape({6}).status().code(), ErrorCode::kInvalidArgument);
}

TEST(Tensor, BorrowedConstIsReadOnly) {
  const float data[4] = {1, 2, 3, 4};
  Tensor b = Tensor::borrow(static_cast<const void*>(data), {4}, DType::kF32);
  EXPECT_TRUE(b.read_only());
  Tensor src = testing::random_tensor({4}, 4);
  EXPECT_EQ(b.copy_from(src).code(), ErrorCode::kInvalidArgument);
}

TEST(Tensor, CopyIntoStridedView) {
  Tensor t = Tensor::zeros({3, 4}, DType::kF32).value();
  Tensor v = t.narrow(1, 1, 2).value();
  Tensor src = testing::random_tensor({3, 2}, 5);
  ASSERT_TRUE(v.copy_from(src).is_ok());
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(t.data<float>()[i * 4 + 0], 0.0f);
    EXPECT_EQ(t.data<float>()[i * 4 + 1], src.data<float>()[i * 2]);
    EXPECT_EQ(t.data<float>()[i * 4 + 2], src.data<float>()[i * 2 + 1]);
    EXPECT_EQ(t.data<float>()[i * 4 + 3], 0.0f);
  }
}

TEST(DType, Bf16RoundsToNearestEven) {
  EXPECT_EQ(f32_to_bf16(1.0f), 0x3f80);
  // 1 + 2^-8 is halfway between bf16 1.0 and 1.0078125: ties to even (1.0).
  EXPECT_EQ(f32_to_bf16(1.00390625f), 0x3f80);
  EXPECT_EQ(f32_to_bf16(1.01171875f), 0x3f82);  // halfway, rounds up to even
  EXPECT_TRUE(std::isnan(bf16_to_f32(f32_to_bf16(std::numeric_limits<float>::quiet_NaN()))));
  EXPECT_EQ(bf16_to_f32(f32_to_bf16(-2.5f)), -2.5f);
}

TEST(DType, F16KnownValues) {
  EXPECT_EQ(f32_to_f16(1.0f), 0x3c00);
  EXPECT_EQ(f32_to_f16(-2.0f), 0xc000);
  EXPECT_EQ(f32_to_f16(65504.0f), 0x7bff);
  EXPECT_EQ(f32_to_f16(65520.0f), 0x7c00);                 // rounds to +Inf
  EXPECT_EQ(f32_to_f16(5.9604644775390625e-8f), 0x0001);   // smallest subnormal
  EXPECT_EQ(f32_to_f16(2.98023223876953125e-8f), 0x0000);  // half of it: ties to even
  EXPECT_EQ(f32_to_f16(6.103515625e-05f), 0x0400);         // smallest normal
  EXPECT_EQ(f16_to_f32(0x0001), 5.9604644775390625e-8f);
  EXPECT_EQ(f16_to_f32(0x03ff), 6.097555160522461e-05f);
  EXPECT_TRUE(std::isinf(f16_to_f32(0x7c00)));
  EXPECT_TRUE(std::isnan(f16_to_f32(0x7e00)));
}

TEST(DType, F16RoundTripsEveryFiniteValue) {
  for (uint32_t h = 0; h < 0x10000; ++h) {
    const auto hh = static_cast<uint16_t>(h);
    if ((hh & 0x7c00) == 0x7c00) continue;
    ASSERT_EQ(f32_to_f16(f16_to_f32(hh)), hh) << std::hex << h;
  }
}

TEST(Tensor, ToConvertsDtypes) {
  Tensor t = testing::random_tensor({17}, 6);
  Tensor h = t.to(DType::kF16).value();
  Tensor back = h.to(DType::kF32).value();
  EXPECT_LT(testing::rel_l2(back, t), 1e-3);
  EXPECT_GT(testing::rel_l2(back, t), 0.0);
}

}  // namespace
}  // namespace grasprt
