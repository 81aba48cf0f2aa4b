// Shared fixtures of the model tests: the shared diffusers reference folder,
// its U-Net converted once to a .grw, and npy loading.
#pragma once

#include <gtest/gtest.h>

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "engine/npy.hpp"
#include "tests/common/test_util.hpp"
#include "weights/converter.hpp"
#include "weights/reader.hpp"

namespace grasprt::testing {

// shared/ lies beside the repository root, as in every checkout of this project.
inline const std::string kDiffusersRef =
    std::string(GRASPRT_SOURCE_DIR) + "/../shared/reference/diffusers/";

inline Tensor load_npy_f32(const std::string& path) {
  auto t = read_npy(path);
  EXPECT_TRUE(t.is_ok()) << path << ": " << t.status().to_string();
  if (!t) return Tensor();
  auto f = t->to(DType::kF32);
  EXPECT_TRUE(f.is_ok());
  return f.value();
}

inline nlohmann::json load_json(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return nlohmann::json::parse(ss.str());
}

// The shared U-Net + its config as one .grw (prefix "unet"), written once per
// test binary into its own folder (not the first caller's temp_dir(), which
// that test may wipe by calling temp_dir() again).
inline const std::string& reference_unet_grw() {
  static const std::string path = [] {
    const std::filesystem::path d = std::filesystem::path(GRASPRT_BINARY_DIR) / "test_tmp" /
                                    ("reference_unet." + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    const std::string out = (d / "reference_unet.grw").string();
    weights::ConvertOptions o;
    o.inputs.push_back({"unet", kDiffusersRef + "unet.safetensors"});
    o.configs.push_back({"unet", kDiffusersRef + "unet_config.json"});
    o.output = out;
    auto r = weights::convert_safetensors(o);
    EXPECT_TRUE(r.is_ok()) << r.status().to_string();
    return out;
  }();
  return path;
}

}  // namespace grasprt::testing
