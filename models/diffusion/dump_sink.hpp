// Named intermediate tensors of a model pass (`grasprt compare --dump`).
//
// A pass handed a sink offers each module's output under its diffusers /
// transformers module path ("down_blocks.1.resnets.0", "text_model.encoder.
// layers.3", "decoder.mid_block.attentions.0", "step.7.latent") at the
// module's boundary. With no sink (a null pointer in the pass) the cost is one
// pointer test per module: no allocation, no copy, and the planned U-Net path
// stays allocation-free. The sink only reads what it is offered and keeps a
// private copy (views into planned memory are reused later), so dumping never
// changes a result.
//
// Listing mode records every offered name instead (what `--list-dumps`
// prints); a pass may then skip work that only feeds a dump.
#pragma once

#include <map>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include "engine/status.hpp"
#include "engine/tensor.hpp"

namespace grasprt::diffusion {

class DumpSink {
 public:
  // Keeps a copy of each of `wanted` when offered.
  explicit DumpSink(const std::vector<std::string>& wanted);
  // Keeps nothing; records every offered name in order (duplicates once).
  static DumpSink listing();

  bool is_listing() const { return listing_; }
  // True when `name`'s value should be computed and offered (listing mode:
  // false; the name is recorded by note() / offer()).
  bool wants(std::string_view name) const;
  // Records `name` (listing) or copies `value` when wanted. Offering a name
  // twice keeps the last value.
  Status offer(std::string_view name, const Tensor& value);
  // Listing mode: records `name` without a value (for dumps whose value is
  // computed only on request, e.g. attention probabilities).
  void note(std::string_view name);

  const std::vector<std::string>& offered() const { return offered_; }
  const std::map<std::string, Tensor, std::less<>>& kept() const { return kept_; }
  // Wanted names that were never offered (e.g. a layer after an early stop).
  std::vector<std::string> missing() const;

 private:
  DumpSink() = default;
  bool listing_ = false;
  std::set<std::string, std::less<>> wanted_;
  std::vector<std::string> offered_;
  std::set<std::string, std::less<>> offered_set_;
  std::map<std::string, Tensor, std::less<>> kept_;
};

// Up to `count` entries of `valid` nearest to `name` (Levenshtein distance,
// ties in `valid`'s order).
std::vector<std::string> nearest_names(std::string_view name, const std::vector<std::string>& valid,
                                       size_t count = 3);
// kNotFound "unknown dump name 'X' (nearest: a, b, c)" for the first entry
// of `wanted` not in `valid`.
Status check_dump_names(const std::vector<std::string>& wanted,
                        const std::vector<std::string>& valid);

}  // namespace grasprt::diffusion
