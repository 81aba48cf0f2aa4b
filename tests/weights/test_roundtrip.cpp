#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "engine/rng.hpp"
#include "tests/common/test_util.hpp"
#include "tests/weights/grw_bytes.hpp"
#include "weights/reader.hpp"
#include "weights/writer.hpp"

namespace grasprt::weights {
namespace {

using testing::Bytes;

std::vector<std::byte> pattern(size_t n, uint64_t seed, FileDType dt) {
  std::vector<std::byte> v(n);
  Philox rng(seed);
  for (auto& b : v) b = static_cast<std::byte>(rng.below(256));
  if (dt == FileDType::kBool)
    for (auto& b : v) b &= std::byte{1};
  return v;
}

Result<WeightsFile> open_bytes(const Bytes& b, Verify v = Verify::kLazy) {
  auto owner = std::make_shared<Bytes>(b);
  return WeightsFile::from_memory(owner, owner->data(), owner->size(), {v});
}

TEST(WeightsRoundTrip, EveryDtypeAndRankZeroToEight) {
  Writer w;
  std::vector<std::vector<std::byte>> payloads;
  for (uint16_t d = 1; d <= kMaxKnownDType; ++d) {
    const auto dt = static_cast<FileDType>(d);
    for (int rank = 0; rank <= 8; ++rank) {
      Shape s = Shape::from(nullptr, 0).value();
      std::vector<int64_t> dims;
      for (int k = 0; k < rank; ++k) dims.push_back(1 + (k + d) % 3);
      s = Shape::from(dims.data(), rank).value();
      payloads.push_back(
          pattern(static_cast<size_t>(s.numel()) * file_dtype_size(dt), d * 100 + rank, dt));
      ASSERT_TRUE(w.add_tensor(file_dtype_name(dt) + ".rank" + std::to_string(rank), dt, s,
                               payloads.back().data(), payloads.back().size())
                      .is_ok());
    }
  }
  const std::string path = grasprt::testing::temp_dir() + "/all.grw";
  ASSERT_TRUE(w.write(path).is_ok());
  auto f = WeightsFile::open(path, {Verify::kOnLoad});
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  ASSERT_EQ(f->tensors().size(), payloads.size());
  size_t i = 0;
  for (uint16_t d = 1; d <= kMaxKnownDType; ++d) {
    const auto dt = static_cast<FileDType>(d);
    for (int rank = 0; rank <= 8; ++rank, ++i) {
      const std::string name = file_dtype_name(dt) + ".rank" + std::to_string(rank);
      const TensorInfo* t = f->find(name);
      ASSERT_NE(t, nullptr) << name;
      EXPECT_EQ(t->dtype, dt);
      EXPECT_EQ(t->shape.rank(), rank);
      EXPECT_EQ(t->offset % 64, 0u);
      EXPECT_EQ(f->crc_state(i), CrcState::kOk);
      auto raw = f->bytes(name);
      ASSERT_TRUE(raw.is_ok());
      ASSERT_EQ(raw->size(), payloads[i].size());
      EXPECT_EQ(std::memcmp(raw->data(), payloads[i].data(), raw->size()), 0) << name;
      auto view = f->get(name);
      if (to_engine_dtype(dt)) {
        ASSERT_TRUE(view.is_ok()) << view.status().to_string();
        EXPECT_EQ(view->raw(), static_cast<const void*>(raw->data())) << "zero-copy";
        EXPECT_EQ(reinterpret_cast<uintptr_t>(view->raw()) % 64, 0u);
        EXPECT_EQ(view->dtype(), *to_engine_dtype(dt));
        EXPECT_EQ(view->shape(), t->shape);
      } else {
        EXPECT_EQ(view.status().code(), ErrorCode::kUnsupported) << name;
        EXPECT_NE(view.status().message().find(name), std::string::npos);
      }
    }
  }
  EXPECT_TRUE(f->verify_all().is_ok());
}

TEST(WeightsRoundTrip, EngineTensorsViewsOutliveTheFile) {
  const Tensor a = grasprt::testing::random_tensor({3, 5}, 1);
  const Tensor strided = grasprt::testing::random_tensor({4, 6}, 2).narrow(1, 1, 3).value();
  Writer w;
  ASSERT_TRUE(w.add_tensor("a", a).is_ok());
  ASSERT_TRUE(w.add_tensor("strided", strided).is_ok());
  ASSERT_TRUE(w.add_tensor("a_bf16", a.to(DType::kBF16).value()).is_ok());
  const std::string path = grasprt::testing::temp_dir() + "/t.grw";
  ASSERT_TRUE(w.write(path).is_ok());
  Tensor view;
  {
    auto f = WeightsFile::open(path).value();
    view = f.require("strided", {4, 3}, DType::kF32).value();
    EXPECT_TRUE(view.read_only());
    EXPECT_EQ(grasprt::testing::rel_l2(f.get("a").value(), a), 0.0);
    EXPECT_EQ(grasprt::testing::rel_l2(f.get("a_bf16").value(), a.to(DType::kBF16).value()), 0.0);
  }
  std::filesystem::remove(path);  // the mapping still pins the bytes
  EXPECT_EQ(grasprt::testing::rel_l2(view, strided), 0.0);
}

TEST(WeightsRoundTrip, MetadataOfEveryType) {
  Writer w;
  w.set_metadata("u8", uint8_t{250});
  w.set_metadata("i8", int8_t{-7});
  w.set_metadata("u16", uint16_t{65000});
  w.set_metadata("i16", int16_t{-30000});
  w.set_metadata("u32", uint32_t{4000000000u});
  w.set_metadata("i32", int32_t{-2000000000});
  w.set_metadata("u64", std::numeric_limits<uint64_t>::max());
  w.set_metadata("i64", std::numeric_limits<int64_t>::min());
  w.set_metadata("f32", 1.5f);
  w.set_metadata("f64", -0.1);
  w.set_metadata("bool", true);
  w.set_metadata("string", std::string("h\xc3\xa9llo"));
  w.set_metadata("empty_string", std::string());
  w.set_metadata("a.u8", std::vector<uint8_t>{1, 2, 255});
  w.set_metadata("a.i8", std::vector<int8_t>{-1, 2});
  w.set_metadata("a.u16", std::vector<uint16_t>{1, 65535});
  w.set_metadata("a.i16", std::vector<int16_t>{-5});
  w.set_metadata("a.u32", std::vector<uint32_t>{7, 8, 9});
  w.set_metadata("a.i32", std::vector<int32_t>{320, 640, 1280, 1280});
  w.set_metadata("a.u64", std::vector<uint64_t>{1ull << 63});
  w.set_metadata("a.i64", std::vector<int64_t>{-1, 0, 1});
  w.set_metadata("a.f32", std::vector<float>{0.5f, NAN, -INFINITY});
  w.set_metadata("a.f64", std::vector<double>{1e300});
  w.set_metadata("a.bool", std::vector<bool>{true, false, true});
  w.set_metadata("a.string", std::vector<std::string>{"</w>", "", "\xe4\xb8\xad"});
  w.set_metadata("a.empty", std::vector<float>{});
  auto bytes = w.to_bytes();
  ASSERT_TRUE(bytes.is_ok());
  auto f = open_bytes(*bytes);
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  const Metadata& m = f->metadata();
  ASSERT_EQ(m.size(), w.metadata().size());
  for (size_t i = 0; i < m.size(); ++i) {
    const auto& got = m.entries()[i];
    const auto& want = w.metadata().entries()[i];
    EXPECT_EQ(got.key, want.key);
    EXPECT_EQ(got.value.type_name(), want.value.type_name()) << got.key;
    if (got.key != "a.f32") {
      EXPECT_TRUE(got.value == want.value) << got.key;
    }
  }
  const auto f32s = m.get<std::vector<float>>("a.f32").value();
  EXPECT_EQ(f32s[0], 0.5f);
  EXPECT_TRUE(std::isnan(f32s[1]));
  EXPECT_EQ(m.get<uint64_t>("u64").value(), std::numeric_limits<uint64_t>::max());
  EXPECT_EQ(m.get<std::string>("string").value(), "h\xc3\xa9llo");
  EXPECT_EQ(m.get_int("u32").value(), 4000000000);
  EXPECT_EQ(m.get_int("i8").value(), -7);
  EXPECT_EQ(m.get_number("f32").value(), 1.5);
  // Specific errors.
  EXPECT_EQ(m.get<float>("missing").status().code(), ErrorCode::kNotFound);
  EXPECT_NE(m.get<float>("missing").status().message().find("'missing'"), std::string::npos);
  auto mismatch = m.get<float>("f64");
  EXPECT_EQ(mismatch.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(mismatch.status().message().find("is f64, not f32"), std::string::npos)
      << mismatch.status().message();
  EXPECT_EQ(m.get_int("u64").status().code(), ErrorCode::kOutOfRange);
  EXPECT_EQ(m.get_int("string").status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(m.get<std::vector<int64_t>>("a.i32").status().code(), ErrorCode::kInvalidArgument);
}

TEST(WeightsRoundTrip, LargeAndEmptyTensors) {
  const size_t n = size_t{64} << 20;  // 64 MiB
  std::vector<std::byte> big = pattern(n, 5, FileDType::kU8);
  Writer w;
  ASSERT_TRUE(w.add_tensor("empty_first", FileDType::kF32, {0}, nullptr, 0).is_ok());
  ASSERT_TRUE(w.add_tensor("big", FileDType::kF32, {4, int64_t(n / 16)}, big.data(), n).is_ok());
  ASSERT_TRUE(w.add_tensor("empty_mid", FileDType::kBF16, {3, 0, 2}, nullptr, 0).is_ok());
  ASSERT_TRUE(
      w.add_tensor("scalar", FileDType::kI64, Shape::from(nullptr, 0).value(), big.data(), 8)
          .is_ok());
  ASSERT_TRUE(w.add_tensor("empty_last", FileDType::kU8, {0}, nullptr, 0).is_ok());
  const std::string path = grasprt::testing::temp_dir() + "/big.grw";
  ASSERT_TRUE(w.write(path).is_ok());
  auto f = WeightsFile::open(path, {Verify::kOnLoad});
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  auto b = f->bytes("big").value();
  ASSERT_EQ(b.size(), n);
  EXPECT_EQ(std::memcmp(b.data(), big.data(), n), 0);
  EXPECT_EQ(f->get("empty_mid").value().numel(), 0);
  EXPECT_EQ(f->get("empty_last").value().numel(), 0);
  EXPECT_EQ(f->get("scalar").value().numel(), 1);
  EXPECT_EQ(f->file_size(), f->find("empty_last")->offset);
  // An empty file (no tensors, no metadata) is valid too.
  auto empty = Writer().to_bytes().value();
  EXPECT_EQ(empty.size(), 64u);
  EXPECT_TRUE(open_bytes(empty).is_ok());
}

// Verification modes: lazy catches corruption on first use, off never does,
// on-load fails at open, and the error names the tensor.
TEST(WeightsRoundTrip, VerificationModes) {
  std::vector<float> a(100, 1.0f), b(50, 2.0f);
  Writer w;
  ASSERT_TRUE(w.add_tensor("good", FileDType::kF32, {100}, a.data(), 400).is_ok());
  ASSERT_TRUE(w.add_tensor("bad", FileDType::kF32, {50}, b.data(), 200).is_ok());
  Bytes bytes = w.to_bytes().value();
  const auto off = static_cast<size_t>(open_bytes(bytes)->find("bad")->offset);
  bytes[off + 17] ^= std::byte{0x10};
  {
    auto f = open_bytes(bytes, Verify::kLazy).value();
    EXPECT_TRUE(f.get("good").is_ok());
    EXPECT_EQ(f.crc_state(1), CrcState::kUnchecked);
    auto g = f.get("bad");
    EXPECT_EQ(g.status().code(), ErrorCode::kChecksumMismatch);
    EXPECT_NE(g.status().message().find("tensor 'bad'"), std::string::npos);
    EXPECT_EQ(f.crc_state(1), CrcState::kMismatch);
  }
  {
    auto f = open_bytes(bytes, Verify::kOff).value();
    EXPECT_TRUE(f.get("bad").is_ok());
    EXPECT_EQ(f.verify_all().code(), ErrorCode::kChecksumMismatch);
  }
  auto f = open_bytes(bytes, Verify::kOnLoad);
  EXPECT_EQ(f.status().code(), ErrorCode::kChecksumMismatch);
  EXPECT_NE(f.status().message().find("tensor 'bad'"), std::string::npos);
}

TEST(WeightsRoundTrip, RequireNamesTheTensor) {
  std::vector<float> a(6, 0.0f);
  Writer w;
  ASSERT_TRUE(w.add_tensor("conv.weight", FileDType::kF32, {2, 3}, a.data(), 24).is_ok());
  auto f = open_bytes(w.to_bytes().value()).value();
  EXPECT_TRUE(f.require("conv.weight", {2, 3}, DType::kF32).is_ok());
  auto s = f.require("conv.weight", {3, 2}, DType::kF32);
  EXPECT_EQ(s.status().code(), ErrorCode::kShapeMismatch);
  EXPECT_NE(s.status().message().find("'conv.weight' has shape [2, 3], expected [3, 2]"),
            std::string::npos);
  auto d = f.require("conv.weight", {2, 3}, DType::kBF16);
  EXPECT_EQ(d.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(d.status().message().find("dtype f32, expected bf16"), std::string::npos);
  auto n = f.require("conv.bias", {2}, DType::kF32);
  EXPECT_EQ(n.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(n.status().message().find("'conv.bias'"), std::string::npos);
}

TEST(WeightsRoundTrip, WriterRejectsBadInput) {
  std::vector<float> a(4);
  Writer w;
  EXPECT_TRUE(w.add_tensor("x", FileDType::kF32, {4}, a.data(), 16).is_ok());
  EXPECT_EQ(w.add_tensor("x", FileDType::kF32, {4}, a.data(), 16).code(),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(w.add_tensor("y", FileDType::kF32, {4}, a.data(), 12).code(),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(w.add_tensor("", FileDType::kF32, {4}, a.data(), 16).code(),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(w.add_tensor(std::string(513, 'n'), FileDType::kF32, {4}, a.data(), 16).code(),
            ErrorCode::kInvalidArgument);
  EXPECT_EQ(w.add_tensor("z", static_cast<FileDType>(99), {4}, a.data(), 16).code(),
            ErrorCode::kInvalidArgument);
  w.set_metadata("bad key", 1.0);
  EXPECT_EQ(w.to_bytes().status().code(), ErrorCode::kInvalidArgument);
}

// A failed write leaves an existing file byte-identical and no temporary.
TEST(WeightsRoundTrip, WriterNeverClobbersOnFailure) {
  const std::string dir = grasprt::testing::temp_dir();
  const std::string path = dir + "/keep.grw";
  {
    std::vector<float> a(4, 3.0f);
    Writer ok;
    ASSERT_TRUE(ok.add_tensor("a", FileDType::kF32, {4}, a.data(), 16).is_ok());
    ASSERT_TRUE(ok.write(path).is_ok());
  }
  const auto before = std::filesystem::file_size(path);
  Writer bad;
  bad.set_metadata("", int32_t{1});  // invalid key: fails during layout
  EXPECT_EQ(bad.write(path).code(), ErrorCode::kInvalidArgument);
  // The target's parent does not exist: the temporary cannot be created.
  EXPECT_EQ(Writer().write(dir + "/no/such/dir/x.grw").code(), ErrorCode::kIo);
  // Rename over a directory fails after the temporary was written.
  std::filesystem::create_directory(dir + "/adir");
  EXPECT_EQ(Writer().write(dir + "/adir").code(), ErrorCode::kIo);
  EXPECT_EQ(std::filesystem::file_size(path), before);
  EXPECT_TRUE(WeightsFile::open(path, {Verify::kOnLoad}).is_ok());
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos) << e.path();
  }
}

// Forward compatibility (docs section 8): a newer minor's unknown dtype and
// metadata type are skippable; in a same-minor file they are corruption.
TEST(WeightsRoundTrip, NewerMinorUnknownDtypeIsSkippable) {
  std::vector<float> a(4, 1.0f), b(2, 2.0f);
  Writer w;
  w.set_metadata("known", int32_t{5});
  w.set_metadata("future", int32_t{6});
  ASSERT_TRUE(w.add_tensor("future_tensor", FileDType::kF32, {4}, a.data(), 16).is_ok());
  ASSERT_TRUE(w.add_tensor("b", FileDType::kF32, {2}, b.data(), 8).is_ok());
  Bytes bytes = w.to_bytes().value();
  const auto fields = testing::tensor_fields(bytes, 0);
  testing::put_at<uint16_t>(&bytes, fields.dtype, 200);
  // Metadata entry 1 ("future"): type byte after u16 len + 6 key bytes.
  const size_t second_entry = 64 + (2 + 5 + 1 + 8 + 4);
  testing::put_at<uint8_t>(&bytes, second_entry + 2 + 6, 77);
  testing::reseal_header(&bytes);

  auto same_minor = open_bytes(bytes);
  EXPECT_EQ(same_minor.status().code(), ErrorCode::kCorruptFile);
  EXPECT_NE(same_minor.status().message().find("unknown value type 77"), std::string::npos)
      << same_minor.status().message();

  testing::put_at<uint16_t>(&bytes, preamble::kMinor, kMinorVersion + 1);
  testing::reseal_header(&bytes);
  auto f = open_bytes(bytes, Verify::kOnLoad);
  ASSERT_TRUE(f.is_ok()) << f.status().to_string();
  EXPECT_EQ(f->minor_version(), kMinorVersion + 1);
  EXPECT_TRUE(f->metadata().contains("known"));
  EXPECT_FALSE(f->metadata().contains("future"));
  const TensorInfo* t = f->find("future_tensor");
  ASSERT_NE(t, nullptr);
  EXPECT_FALSE(t->known_dtype());
  EXPECT_EQ(t->byte_length, 16u);
  auto g = f->get("future_tensor");
  EXPECT_EQ(g.status().code(), ErrorCode::kUnsupported);
  EXPECT_NE(g.status().message().find("dtype#200"), std::string::npos);
  EXPECT_TRUE(f->bytes("future_tensor").is_ok());
  EXPECT_TRUE(f->get("b").is_ok());
}

// Lazy verification from several threads: every access sees a verified
// tensor, and each cached state ends up kOk.
TEST(WeightsRoundTrip, LazyVerificationFromSeveralThreads) {
  std::vector<float> a(4096, 0.25f);
  Writer w;
  for (int i = 0; i < 64; ++i) {
    ASSERT_TRUE(
        w.add_tensor("t" + std::to_string(i), FileDType::kF32, {4096}, a.data(), a.size() * 4)
            .is_ok());
  }
  auto f = open_bytes(w.to_bytes().value(), Verify::kLazy).value();
  std::vector<int> failures(4, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 64; ++i)
        failures[static_cast<size_t>(t)] +=
            f.get("t" + std::to_string((i * 7 + t) % 64)).is_ok() ? 0 : 1;
    });
  }
  for (auto& th : threads) th.join();
  for (int x : failures) EXPECT_EQ(x, 0);
  for (size_t i = 0; i < 64; ++i) EXPECT_EQ(f.crc_state(i), CrcState::kOk);
}

}  // namespace
}  // namespace grasprt::weights
