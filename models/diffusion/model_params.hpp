// Binding a model to a .grw weights file: parameters are looked up by their
// diffusers / transformers state_dict names under a prefix ("unet.",
// "vae.", "text_encoder."), with shape checks that name the tensor, and a
// model config rebuilt from the file's typed metadata ("<prefix>.config.*",
// what `grasprt convert --config PREFIX=config.json` embeds).
#pragma once

#include <string>
#include <vector>

#include "engine/status.hpp"
#include "engine/tensor.hpp"
#include "weights/reader.hpp"

namespace grasprt::diffusion {

class ParamSource {
 public:
  // `prefix` "" or e.g. "unet" (names become "unet.<name>").
  ParamSource(const weights::WeightsFile* file, std::string prefix)
      : file_(file), prefix_(std::move(prefix)), root_len_(prefix_.size()) {}
  ParamSource sub(const std::string& child) const;  // prefix + "." + child
  // The same source for a model that only runs forward: conv / linear layers
  // loaded through it pack no VJP operand (a second copy of every weight);
  // their vjp_input() is then kInvalidArgument. Inherited by sub().
  ParamSource inference_only() const {
    ParamSource s = *this;
    s.with_vjp_ = false;
    return s;
  }
  bool with_vjp() const { return with_vjp_; }
  // The f32 tensor `name` with exactly `shape`. A borrowed view of the mapped
  // file when it is stored as f32, otherwise a converted owning copy.
  // kNotFound / kShapeMismatch name the full tensor name.
  Result<Tensor> get(const std::string& name, const Shape& shape) const;
  // Drops the resident file pages under `view` (a tensor get() returned)
  // once it has been packed (WeightsFile::release_resident_pages).
  void release(const Tensor& view) const;
  const std::string& prefix() const { return prefix_; }
  // The module path inside the model: the prefix without the root given at
  // construction ("unet.down_blocks.0.resnets.1" -> "down_blocks.0.resnets.1").
  std::string module_name() const;
  const weights::WeightsFile* file() const { return file_; }

 private:
  std::string full(const std::string& name) const;
  const weights::WeightsFile* file_;
  std::string prefix_;
  bool with_vjp_ = true;
  size_t root_len_ = 0;
};

// The JSON object of the config embedded under "<prefix>.config." (or
// "config." for an empty prefix): dotted keys become nested objects, typed
// values JSON values; strings that hold embedded JSON text (null, arrays of
// objects) are parsed back. kNotFound when no such key exists.
Result<std::string> config_json_from_metadata(const weights::WeightsFile& file,
                                              const std::string& prefix);

}  // namespace grasprt::diffusion
