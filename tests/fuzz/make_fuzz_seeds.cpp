// Writes the seed corpus of the fuzz targets into DIR/reader and
// DIR/safetensors: small valid files covering every dtype, metadata type,
// ranks 0..8 and empty tensors.
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "weights/writer.hpp"

using namespace grasprt;
using namespace grasprt::weights;

namespace {

void save(const std::string& path, const std::vector<std::byte>& b) {
  std::ofstream(path, std::ios::binary)
      .write(reinterpret_cast<const char*>(b.data()), static_cast<std::streamsize>(b.size()));
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_fuzz_seeds DIR\n");
    return 2;
  }
  const std::string dir = argv[1];
  std::filesystem::create_directories(dir + "/reader");
  std::filesystem::create_directories(dir + "/safetensors");
  std::vector<std::byte> payload(512);
  for (size_t i = 0; i < payload.size(); ++i) payload[i] = static_cast<std::byte>(i % 2);

  save(dir + "/reader/empty.grw", Writer().to_bytes().value());
  {
    Writer w;
    w.set_metadata("u8", uint8_t{1});
    w.set_metadata("i64", int64_t{-5});
    w.set_metadata("f32", 0.5f);
    w.set_metadata("f64", 2.0);
    w.set_metadata("bool", true);
    w.set_metadata("str", std::string("text"));
    w.set_metadata("ai32", std::vector<int32_t>{1, 2, 3});
    w.set_metadata("astr", std::vector<std::string>{"a", "bc", ""});
    w.set_metadata("abool", std::vector<bool>{true, false});
    save(dir + "/reader/metadata.grw", w.to_bytes().value());
  }
  {
    Writer w;
    for (uint16_t d = 1; d <= kMaxKnownDType; ++d) {
      const auto dt = static_cast<FileDType>(d);
      const Shape s = {int64_t(d % 3 + 1), 2};
      (void)w.add_tensor("t" + std::to_string(d), dt, s, payload.data(),
                         static_cast<uint64_t>(s.numel()) * file_dtype_size(dt));
    }
    (void)w.add_tensor("empty", FileDType::kF32, {0, 3}, nullptr, 0);
    (void)w.add_tensor("scalar", FileDType::kF64, Shape::from(nullptr, 0).value(), payload.data(),
                       8);
    (void)w.add_tensor("rank8", FileDType::kU8, {1, 2, 1, 2, 1, 2, 1, 2}, payload.data(), 16);
    save(dir + "/reader/dtypes.grw", w.to_bytes().value());
  }
  const std::string header =
      R"({"__metadata__":{"k":"v"},"a":{"dtype":"F32","shape":[2],"data_offsets":[0,8]},)"
      R"("b":{"dtype":"BF16","shape":[1,2],"data_offsets":[8,12]}})";
  std::string st(8, '\0');
  const uint64_t n = header.size();
  std::memcpy(st.data(), &n, 8);
  st += header + std::string(12, '\x01');
  std::ofstream(dir + "/safetensors/two.safetensors", std::ios::binary) << st;
  return 0;
}
