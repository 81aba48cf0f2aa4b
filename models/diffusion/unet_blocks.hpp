// The down / mid / up blocks of UNet2DConditionModel (diffusers names):
//   CrossAttnDownBlock2D / DownBlock2D: per layer resnets.i (+ attentions.i),
//     each output pushed on the skip stack; then downsamplers.0.conv
//     (3x3, stride 2) pushed too, except on the last level.
//   UNetMidBlock2DCrossAttn: resnets.0, attentions.0, resnets.1.
//   UpBlock2D / CrossAttnUpBlock2D: per layer concat(h, skip.pop()) on
//     channels, resnets.i (+ attentions.i); then upsamplers.0.conv after a
//     nearest 2x upsample, except on the last level.
#pragma once

#include <optional>
#include <vector>

#include "models/diffusion/resnet_block2d.hpp"
#include "models/diffusion/transformer2d.hpp"
#include "models/diffusion/unet_config.hpp"

namespace grasprt::diffusion {

class UNetLevelBlock {
 public:
  // Down block `level` of the config (in_ch -> out_ch).
  static Result<UNetLevelBlock> create_down(const ParamSource& root, const UNetConfig& c, int level,
                                            int in_ch);
  // Up block `index` (0 = coarsest); prev_ch: channels coming from below.
  static Result<UNetLevelBlock> create_up(const ParamSource& root, const UNetConfig& c, int index,
                                          int prev_ch);
  static Result<UNetLevelBlock> create_mid(const ParamSource& root, const UNetConfig& c);

  // Down: pushes its outputs on `skips`. Up: pops them. Mid: neither.
  Result<Var> forward(UNetPass& pass, const Var& x, std::vector<Var>& skips) const;

 private:
  enum class Kind { kDown, kMid, kUp };
  Kind kind_ = Kind::kDown;
  std::string name_, resample_name_;  // dump names: "down_blocks.1", "...downsamplers.0"
  std::vector<ResnetBlock2D> resnets_;
  std::vector<Transformer2D> attentions_;  // empty, or one per resnet (mid: one)
  std::optional<kernels::Conv> resample_conv_;
};

}  // namespace grasprt::diffusion
