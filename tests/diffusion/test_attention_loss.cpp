#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "engine/rng.hpp"
#include "models/diffusion/attention_loss.hpp"
#include "tests/diffusion/diffusion_test_util.hpp"

namespace grasprt::diffusion {
namespace {

// Rows of softmax(scale * N(0,1)) logits: probability maps with contrast.
std::vector<float> prob_rows(int rows, int cols, double scale, uint64_t seed) {
  std::vector<float> z(static_cast<size_t>(rows) * cols);
  Philox(seed).fill_normal(z.data(), z.size());
  for (int r = 0; r < rows; ++r) {
    float* p = z.data() + static_cast<size_t>(r) * cols;
    double mx = -1e30, s = 0;
    for (int c = 0; c < cols; ++c) mx = std::max(mx, scale * p[c]);
    std::vector<double> e(static_cast<size_t>(cols));
    for (int c = 0; c < cols; ++c) s += (e[static_cast<size_t>(c)] = std::exp(scale * p[c] - mx));
    for (int c = 0; c < cols; ++c) p[c] = static_cast<float>(e[static_cast<size_t>(c)] / s);
  }
  return z;
}

struct LossCase {
  std::string name;
  std::vector<int> keys, corners;
  double lam = 0.5;
  bool worst = false;
  float self_gain = 1.0f;  // > 1 pushes some smoothed maxima above 1 (inactive hinges)
};

struct Prepared {
  LossCase c;
  std::string dir;
  std::vector<float> cross, self_attn;
};

Prepared prepare(const LossCase& c, const std::string& root, nlohmann::json* spec) {
  const int grid = 16, P = 256, n = 77;
  Prepared p{c, root + "/" + c.name, prob_rows(P, n, 0.05, 11),
             prob_rows(P, P, 2.5, 12)};  // near-uniform cross maps
  std::filesystem::create_directories(p.dir);
  for (float& x : p.self_attn) x *= c.self_gain;
  testutil::save_f32(p.dir + "/cross.npy", p.cross, {P, n});
  testutil::save_f32(p.dir + "/self.npy", p.self_attn, {P, P});
  spec->push_back({{"cross", p.dir + "/cross.npy"},
                   {"self", p.dir + "/self.npy"},
                   {"key_tokens", c.keys},
                   {"corner_cells", c.corners},
                   {"lam", c.lam},
                   {"grid", grid},
                   {"worst_token", c.worst},
                   {"out", p.dir}});
  return p;
}

void check_case(const Prepared& p) {
  const LossCase& c = p.c;
  SCOPED_TRACE(c.name);
  const int n = 77;
  AttentionLossOptions o;
  o.lambda = c.lam;
  o.worst_token = c.worst;
  std::vector<float> dc(p.cross.size()), ds(p.self_attn.size());
  auto v = attention_loss(p.cross, n, p.self_attn, c.keys, c.corners, o, dc, ds);
  ASSERT_TRUE(v.is_ok()) << v.status().to_string();
  const auto ref = testutil::load_f64(p.dir + "/loss.npy");
  ASSERT_EQ(ref.size(), 3u);
  EXPECT_NEAR(v->loss, ref[0], 1e-9 * std::max(1.0, std::fabs(ref[0])));
  EXPECT_NEAR(v->text_loss, ref[1], 1e-9 * std::max(1.0, std::fabs(ref[1])));
  EXPECT_NEAR(v->image_loss, ref[2], 1e-9 * std::max(1.0, std::fabs(ref[2])));
  if (c.self_gain > 1.0f) {  // the case must mix active and inactive hinges
    int above = 0;
    for (double m : v->corner_max) above += m >= 1.0;
    EXPECT_GT(above, 0);
    EXPECT_LT(above, static_cast<int>(v->corner_max.size()));
  }
  const auto rdc = testutil::load_f64(p.dir + "/d_cross.npy");
  const auto rds = testutil::load_f64(p.dir + "/d_self.npy");
  const double ec = testutil::rel_l2(dc, rdc), es = testutil::rel_l2(ds, rds);
  if (c.keys.empty()) {
    for (float g : dc) ASSERT_EQ(g, 0.0f);
  } else {
    EXPECT_LE(ec, 1e-6);
  }
  if (c.corners.empty()) {
    for (float g : ds) ASSERT_EQ(g, 0.0f);
  } else {
    EXPECT_LE(es, 1e-6);
  }
  std::printf("attention loss %s: L %.9f (ref %.9f), dA rel %.2e, dSA rel %.2e\n", c.name.c_str(),
              v->loss, ref[0], ec, es);
}

// Sum (the paper), A&E's worst token, a mix of active and inactive hinges,
// text-only and image-only: loss values and VJPs vs torch.autograd (f64).
TEST(AttentionLoss, MatchesTorchAutograd) {
  const std::vector<LossCase> cases = {
      {"sum", {1, 3, 4, 9}, {0, 37, 128, 255}, 0.6, false},
      {"worst", {2, 5, 75}, {17, 200}, 0.5, true},
      {"inactive", {1}, {0, 15, 16, 240, 255, 100, 101}, 0.3, false, 9.0f},
      {"text_only", {1, 2, 3}, {}, 1.0, false},
      {"image_only", {}, {5, 6, 7}, 0.0, false},
  };
  const std::string root = grasprt::testing::temp_dir();
  nlohmann::json spec = nlohmann::json::array();
  std::vector<Prepared> prepared;
  for (const auto& c : cases) prepared.push_back(prepare(c, root, &spec));
  std::ofstream(root + "/spec.json") << spec.dump();
  testutil::run_oracle("tests/diffusion/attention_loss_reference.py", {root + "/spec.json"});
  for (const auto& p : prepared) check_case(p);
}

TEST(AttentionLoss, KernelIsAttendAndExcites) {
  const auto k = gaussian_kernel_2d(3, 0.5);
  // 1-D [0.211942, 0.576117, 0.211942] -> centre 0.33191, edge 0.12210, corner 0.04492 (peers.md).
  EXPECT_NEAR(k[4], 0.576117 * 0.576117, 1e-6);
  EXPECT_NEAR(k[1], 0.211942 * 0.576117, 1e-6);
  EXPECT_NEAR(k[0], 0.211942 * 0.211942, 1e-6);
}

TEST(AttentionLoss, AlphaSchedule) {
  EXPECT_DOUBLE_EQ(guidance_step_size(0, 50), 20.0);
  EXPECT_NEAR(guidance_step_size(10, 50), 18.952141659173712, 1e-12);  // shared reference meta.json
  EXPECT_NEAR(guidance_step_size(20, 50), 17.842851423995423, 1e-12);
  EXPECT_NEAR(guidance_step_size(49, 50), 20.0 * std::sqrt(0.5), 1e-12);
}

TEST(AttentionLoss, MeanOverHeadsAndLayers) {
  const int P = 2, K = 2;
  std::vector<float> l0 = {1, 2, 3, 4, 5, 6, 7, 8};  // 2 heads
  std::vector<float> l1 = {9, 10, 11, 12};           // 1 head
  std::vector<std::span<const float>> maps = {l0, l1};
  std::vector<int> heads = {2, 1};
  std::vector<float> out(4);
  ASSERT_TRUE(mean_attention_maps(maps, heads, P, K, out).is_ok());
  EXPECT_FLOAT_EQ(out[0], (1 + 5 + 9) / 3.0f);
  EXPECT_FLOAT_EQ(out[3], (4 + 8 + 12) / 3.0f);
  heads = {3, 1};
  EXPECT_EQ(mean_attention_maps(maps, heads, P, K, out).code(), ErrorCode::kShapeMismatch);
}

TEST(AttentionLoss, RejectsBadIndicesAndShapes) {
  std::vector<float> cross(256 * 10, 0.1f), self_attn(256 * 256, 0.0f);
  AttentionLossOptions o;
  std::vector<int> keys = {0}, corners = {0};
  auto r = attention_loss(cross, 10, self_attn, keys, corners, o);
  EXPECT_EQ(r.status().code(), ErrorCode::kOutOfRange);
  EXPECT_NE(r.status().message().find("key token index 0"), std::string::npos);
  keys = {9};  // n-1 is dropped too
  EXPECT_EQ(attention_loss(cross, 10, self_attn, keys, corners, o).status().code(),
            ErrorCode::kOutOfRange);
  keys = {1};
  corners = {256};
  r = attention_loss(cross, 10, self_attn, keys, corners, o);
  EXPECT_EQ(r.status().code(), ErrorCode::kOutOfRange);
  EXPECT_NE(r.status().message().find("corner cell 256"), std::string::npos);
  corners = {3};
  EXPECT_EQ(attention_loss(cross, 11, self_attn, keys, corners, o).status().code(),
            ErrorCode::kShapeMismatch);
  std::vector<float> small_self(100);
  EXPECT_EQ(attention_loss(cross, 10, small_self, keys, corners, o).status().code(),
            ErrorCode::kShapeMismatch);
  o.kernel_size = 4;
  EXPECT_EQ(attention_loss(cross, 10, self_attn, keys, corners, o).status().code(),
            ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace grasprt::diffusion
