// The weights C API (engine/grasprt.h): zero-copy views, metadata, the verify
// modes, and errors that fill grasprt_error with a message naming the file,
// tensor or key.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "engine/grasprt.h"
#include "tests/common/test_util.hpp"
#include "weights/writer.hpp"

namespace grasprt::weights {
namespace {

class WeightsCApi : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = grasprt::testing::temp_dir();
    path_ = dir_ + "/model.grw";
    for (size_t i = 0; i < a_.size(); ++i) a_[i] = 0.5f * static_cast<float>(i);
    Writer w;
    w.set_metadata("config.layers", uint32_t{12});
    w.set_metadata("config.eps", 1e-5);
    w.set_metadata("config.name", std::string("unet"));
    ASSERT_TRUE(w.add_tensor("conv.weight", FileDType::kF32, {2, 3, 1, 1}, a_.data(), 24).is_ok());
    ASSERT_TRUE(w.add_tensor("ids", FileDType::kI64, {2}, ids_.data(), 16).is_ok());
    ASSERT_TRUE(w.add_tensor("empty", FileDType::kBF16, {0, 4}, nullptr, 0).is_ok());
    ASSERT_TRUE(w.write(path_).is_ok());
  }

  // A copy of the file with one byte of tensor `ids` flipped.
  std::string corrupt_copy() {
    grasprt_weights* w = nullptr;
    grasprt_error err;
    EXPECT_EQ(grasprt_weights_open(path_.c_str(), GRASPRT_VERIFY_OFF, &w, &err), GRASPRT_OK);
    grasprt_tensor_view v;
    EXPECT_EQ(grasprt_weights_find(w, "ids", &v, &err), GRASPRT_OK);
    std::ifstream in(path_, std::ios::binary);
    std::vector<char> bytes((std::istreambuf_iterator<char>(in)), {});
    // The tensor's 16 bytes are unique in this file.
    const char* needle = static_cast<const char*>(v.data);
    auto it = std::search(bytes.begin(), bytes.end(), needle, needle + 16);
    EXPECT_NE(it, bytes.end());
    *(it + 3) ^= 0x40;
    grasprt_weights_close(w);
    const std::string bad = dir_ + "/bad.grw";
    std::ofstream(bad, std::ios::binary)
        .write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    return bad;
  }

  std::string dir_, path_;
  std::vector<float> a_ = std::vector<float>(6);
  std::vector<int64_t> ids_ = {-7, 1LL << 40};
};

TEST_F(WeightsCApi, ViewsAndMetadata) {
  grasprt_weights* w = nullptr;
  grasprt_error err;
  ASSERT_EQ(grasprt_weights_open(path_.c_str(), GRASPRT_VERIFY_ON_LOAD, &w, &err), GRASPRT_OK)
      << err.message;
  ASSERT_NE(w, nullptr);
  EXPECT_EQ(grasprt_weights_tensor_count(w), 3u);
  grasprt_tensor_view v;
  ASSERT_EQ(grasprt_weights_find(w, "conv.weight", &v, &err), GRASPRT_OK);
  EXPECT_STREQ(v.name, "conv.weight");
  EXPECT_EQ(v.dtype, static_cast<uint32_t>(GRASPRT_DTYPE_F32));
  ASSERT_EQ(v.rank, 4u);
  EXPECT_EQ(v.dims[0], 2);
  EXPECT_EQ(v.dims[1], 3);
  EXPECT_EQ(v.dims[2], 1);
  EXPECT_EQ(v.dims[4], 0);
  EXPECT_EQ(v.byte_length, 24u);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(v.data) % 64, 0u);
  EXPECT_EQ(std::memcmp(v.data, a_.data(), 24), 0);
  // Same pointer again: a view, not a copy.
  grasprt_tensor_view again;
  ASSERT_EQ(grasprt_weights_tensor_at(w, 0, &again, &err), GRASPRT_OK);
  EXPECT_EQ(again.data, v.data);
  ASSERT_EQ(grasprt_weights_tensor_at(w, 1, &v, &err), GRASPRT_OK);
  EXPECT_STREQ(v.name, "ids");
  EXPECT_EQ(v.dtype, static_cast<uint32_t>(GRASPRT_DTYPE_I64));
  EXPECT_EQ(static_cast<const int64_t*>(v.data)[1], int64_t{1} << 40);
  ASSERT_EQ(grasprt_weights_find(w, "empty", &v, &err), GRASPRT_OK);
  EXPECT_EQ(v.data, nullptr);
  EXPECT_EQ(v.byte_length, 0u);
  EXPECT_EQ(v.rank, 2u);

  int64_t layers = 0;
  ASSERT_EQ(grasprt_weights_metadata_int(w, "config.layers", &layers, &err), GRASPRT_OK);
  EXPECT_EQ(layers, 12);
  double eps = 0, layers_f = 0;
  ASSERT_EQ(grasprt_weights_metadata_float(w, "config.eps", &eps, &err), GRASPRT_OK);
  EXPECT_EQ(eps, 1e-5);
  ASSERT_EQ(grasprt_weights_metadata_float(w, "config.layers", &layers_f, &err), GRASPRT_OK);
  EXPECT_EQ(layers_f, 12.0);
  const char* name = nullptr;
  size_t len = 0;
  ASSERT_EQ(grasprt_weights_metadata_string(w, "config.name", &name, &len, &err), GRASPRT_OK);
  EXPECT_STREQ(name, "unet");
  EXPECT_EQ(len, 4u);
  EXPECT_EQ(grasprt_weights_verify_all(w, &err), GRASPRT_OK);
  grasprt_weights_close(w);
  grasprt_weights_close(nullptr);
}

TEST_F(WeightsCApi, ErrorsNameFileTensorAndKey) {
  grasprt_weights* w = nullptr;
  grasprt_error err;
  const std::string missing = dir_ + "/nope.grw";
  EXPECT_EQ(grasprt_weights_open(missing.c_str(), GRASPRT_VERIFY_LAZY, &w, &err),
            GRASPRT_NOT_FOUND);
  EXPECT_EQ(err.code, GRASPRT_NOT_FOUND);
  EXPECT_EQ(w, nullptr);
  EXPECT_NE(std::strstr(err.message, missing.c_str()), nullptr) << err.message;
  EXPECT_EQ(grasprt_weights_open(path_.c_str(), 7, &w, &err), GRASPRT_INVALID_ARGUMENT);
  EXPECT_NE(std::strstr(err.message, "unknown verify mode 7"), nullptr) << err.message;
  EXPECT_EQ(grasprt_weights_open(nullptr, GRASPRT_VERIFY_LAZY, &w, &err), GRASPRT_INVALID_ARGUMENT);
  EXPECT_STREQ(err.message, "path is NULL");

  ASSERT_EQ(grasprt_weights_open(path_.c_str(), GRASPRT_VERIFY_LAZY, &w, &err), GRASPRT_OK);
  grasprt_tensor_view v;
  EXPECT_EQ(grasprt_weights_find(w, "conv.bias", &v, &err), GRASPRT_NOT_FOUND);
  EXPECT_NE(std::strstr(err.message, "no tensor 'conv.bias'"), nullptr) << err.message;
  EXPECT_NE(std::strstr(err.message, path_.c_str()), nullptr) << err.message;
  EXPECT_EQ(grasprt_weights_tensor_at(w, 3, &v, &err), GRASPRT_OUT_OF_RANGE);
  EXPECT_NE(std::strstr(err.message, "tensor index 3 >= count 3"), nullptr) << err.message;
  EXPECT_EQ(grasprt_weights_find(w, nullptr, &v, &err), GRASPRT_INVALID_ARGUMENT);
  EXPECT_EQ(grasprt_weights_find(nullptr, "ids", &v, &err), GRASPRT_INVALID_ARGUMENT);
  EXPECT_EQ(grasprt_weights_tensor_count(nullptr), 0u);

  int64_t i = 0;
  EXPECT_EQ(grasprt_weights_metadata_int(w, "config.missing", &i, &err), GRASPRT_NOT_FOUND);
  EXPECT_NE(std::strstr(err.message, "metadata key 'config.missing' not found"), nullptr)
      << err.message;
  EXPECT_NE(std::strstr(err.message, path_.c_str()), nullptr) << err.message;
  EXPECT_EQ(grasprt_weights_metadata_int(w, "config.name", &i, &err), GRASPRT_INVALID_ARGUMENT);
  EXPECT_NE(std::strstr(err.message, "config.name"), nullptr) << err.message;
  const char* s = nullptr;
  EXPECT_EQ(grasprt_weights_metadata_string(w, "config.eps", &s, nullptr, &err),
            GRASPRT_INVALID_ARGUMENT);
  EXPECT_NE(std::strstr(err.message, "metadata 'config.eps' is f64, not string"), nullptr)
      << err.message;
  double d = 0;
  EXPECT_EQ(grasprt_weights_metadata_float(w, "config.name", &d, &err), GRASPRT_INVALID_ARGUMENT);
  // A NULL error pointer is allowed.
  EXPECT_EQ(grasprt_weights_metadata_float(w, "config.name", &d, nullptr),
            GRASPRT_INVALID_ARGUMENT);
  grasprt_weights_close(w);
}

TEST_F(WeightsCApi, VerifyModesOnACorruptTensor) {
  const std::string bad = corrupt_copy();
  grasprt_weights* w = nullptr;
  grasprt_error err;
  EXPECT_EQ(grasprt_weights_open(bad.c_str(), GRASPRT_VERIFY_ON_LOAD, &w, &err),
            GRASPRT_CHECKSUM_MISMATCH);
  EXPECT_NE(std::strstr(err.message, "tensor 'ids'"), nullptr) << err.message;
  EXPECT_NE(std::strstr(err.message, bad.c_str()), nullptr) << err.message;
  EXPECT_EQ(w, nullptr);

  ASSERT_EQ(grasprt_weights_open(bad.c_str(), GRASPRT_VERIFY_LAZY, &w, &err), GRASPRT_OK);
  grasprt_tensor_view v;
  EXPECT_EQ(grasprt_weights_find(w, "conv.weight", &v, &err), GRASPRT_OK);
  EXPECT_EQ(grasprt_weights_find(w, "ids", &v, &err), GRASPRT_CHECKSUM_MISMATCH);
  EXPECT_NE(std::strstr(err.message, "tensor 'ids'"), nullptr) << err.message;
  grasprt_weights_close(w);

  ASSERT_EQ(grasprt_weights_open(bad.c_str(), GRASPRT_VERIFY_OFF, &w, &err), GRASPRT_OK);
  EXPECT_EQ(grasprt_weights_find(w, "ids", &v, &err), GRASPRT_OK);
  EXPECT_EQ(grasprt_weights_verify_all(w, &err), GRASPRT_CHECKSUM_MISMATCH);
  EXPECT_NE(std::strstr(err.message, "tensor 'ids'"), nullptr) << err.message;
  grasprt_weights_close(w);
}

}  // namespace
}  // namespace grasprt::weights
