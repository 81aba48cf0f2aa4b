// Renaming tables for peer checkpoints (e.g. original Stable Diffusion / LDM
// names -> diffusers names), applied by `grasprt convert --map SPEC`.
//
// A table is an ordered list of rules; each rule rewrites the leftmost match
// of its pattern in the current name, and every rule is tried in order (so
// block renames and inner renames compose). Pattern syntax:
//   `^` at the start anchors the pattern at the name's start;
//   `{k}` (k = 0..9) matches a decimal number and captures it.
// Replacement syntax: `{k}` inserts capture k, `{N-k}` inserts N minus it
// (LDM numbers decoder up-blocks in the reverse order of diffusers).
//
// Where the numbering depends on the model's configuration (the LDM U-Net
// numbers its blocks 0..levels*(layers_per_block+1)), a map has integer
// parameters and generates its rules from them: the spec
// `ldm_unet:layers_per_block=2:levels=4` names the map and sets parameters;
// omitted parameters take their documented defaults.
// The tables themselves live one per file next to this one.
#pragma once

#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "engine/status.hpp"

namespace grasprt::weights {

// A rule of a fixed table (string literals).
struct NameRule {
  const char* pattern;
  const char* replacement;
  // The tensor is a 1x1 convolution kernel [O, I, 1, 1] that the target
  // layout stores as a linear weight [O, I].
  bool squeeze_1x1 = false;
};

// A rule of a resolved table (fixed or generated).
struct Rename {
  std::string pattern;
  std::string replacement;
  bool squeeze_1x1 = false;
};

struct NameMapParam {
  const char* name;
  long long default_value;
  long long min_value;
  long long max_value;
  const char* meaning;
};

struct NameMap {
  const char* name;
  const char* summary;
  std::span<const NameRule> rules;  // fixed tables
  // Generated tables: `values` holds one value per entry of `params`, in order,
  // already range-checked.
  std::span<const NameMapParam> params = {};
  std::vector<Rename> (*generate)(std::span<const long long> values) = nullptr;
};

// A table ready to apply: the fixed rules, or the rules generated for the
// spec's parameters.
struct NameTable {
  std::string spec;
  std::vector<Rename> rules;
};

// Every map, in a fixed order.
std::span<const NameMap> name_maps();
// Resolves "NAME[:key=value]...". kNotFound names the map and lists the known
// ones; kInvalidArgument names a bad parameter, value or range.
Result<NameTable> make_name_table(std::string_view spec);

struct MappedName {
  std::string name;
  bool squeeze_1x1 = false;
  bool changed = false;
};
MappedName apply_name_table(const NameTable& table, std::string_view name);

// The maps (one file each).
extern const NameMap kLdmVaeMap;
extern const NameMap kLdmClipTextMap;
extern const NameMap kDiffusersVaeLegacyAttentionMap;
extern const NameMap kLdmUnetMap;

}  // namespace grasprt::weights
