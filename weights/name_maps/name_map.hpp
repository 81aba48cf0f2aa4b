// Renaming tables for peer checkpoints (e.g. original Stable Diffusion / LDM
// names -> diffusers names), applied by `grasprt convert --map NAME`.
//
// A table is an ordered list of rules; each rule rewrites the leftmost match
// of its pattern in the current name, and every rule is tried in order (so
// block renames and inner renames compose). Pattern syntax:
//   `^` at the start anchors the pattern at the name's start;
//   `{k}` (k = 0..9) matches a decimal number and captures it.
// Replacement syntax: `{k}` inserts capture k, `{N-k}` inserts N minus it
// (LDM numbers decoder up-blocks in the reverse order of diffusers).
// The tables themselves live one per file next to this one.
#pragma once

#include <span>
#include <string>
#include <string_view>

#include "engine/status.hpp"

namespace grasprt::weights {

struct NameRule {
  const char* pattern;
  const char* replacement;
  // The tensor is a 1x1 convolution kernel [O, I, 1, 1] that the target
  // layout stores as a linear weight [O, I].
  bool squeeze_1x1 = false;
};

struct NameMap {
  const char* name;
  const char* summary;
  std::span<const NameRule> rules;
};

// Every table, in a fixed order.
std::span<const NameMap> name_maps();
// kNotFound names the table and lists the known ones.
Result<const NameMap*> find_name_map(std::string_view name);

struct MappedName {
  std::string name;
  bool squeeze_1x1 = false;
  bool changed = false;
};
MappedName apply_name_map(const NameMap& map, std::string_view name);

// The tables (one file each).
extern const NameMap kLdmVaeMap;
extern const NameMap kLdmClipTextMap;
extern const NameMap kDiffusersVaeLegacyAttentionMap;

}  // namespace grasprt::weights
