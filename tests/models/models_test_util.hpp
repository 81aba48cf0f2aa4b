// Shared fixtures of the model tests: the shared diffusers reference folder,
// its U-Net converted once to a .grw, and npy loading.
#pragma once

#include <gtest/gtest.h>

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
// test binary.
inline const std::string& reference_unet_grw() {
  static const std::string path = [] {
    const std::string out = temp_dir() + "/reference_unet.grw";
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
