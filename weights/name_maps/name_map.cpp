#include "weights/name_maps/name_map.hpp"

#include <array>
#include <cctype>
#include <optional>

namespace grasprt::weights {
namespace {

using Captures = std::array<std::optional<long long>, 10>;

bool is_digit(char c) {
  return c >= '0' && c <= '9';
}

// Matches `pat` at name[pos...]; returns the end position or npos.
size_t match_at(std::string_view pat, std::string_view name, size_t pos, Captures* caps) {
  size_t i = 0;
  while (i < pat.size()) {
    if (pat[i] == '{' && i + 2 < pat.size() && is_digit(pat[i + 1]) && pat[i + 2] == '}') {
      const auto k = static_cast<size_t>(pat[i + 1] - '0');
      const size_t start = pos;
      long long v = 0;
      while (pos < name.size() && is_digit(name[pos]) && pos - start < 12)
        v = v * 10 + (name[pos++] - '0');
      if (pos == start) return std::string_view::npos;
      (*caps)[k] = v;
      i += 3;
      continue;
    }
    if (pos >= name.size() || name[pos] != pat[i]) return std::string_view::npos;
    ++pos;
    ++i;
  }
  return pos;
}

std::string expand(std::string_view rep, const Captures& caps) {
  std::string out;
  for (size_t i = 0; i < rep.size(); ++i) {
    if (rep[i] == '{') {
      const size_t close = rep.find('}', i);
      const std::string_view body = rep.substr(i + 1, close - i - 1);
      const size_t dash = body.find('-');
      if (dash == std::string_view::npos) {
        out += std::to_string(caps[static_cast<size_t>(body[0] - '0')].value_or(0));
      } else {
        const long long n = std::stoll(std::string(body.substr(0, dash)));
        out += std::to_string(n - caps[static_cast<size_t>(body[dash + 1] - '0')].value_or(0));
      }
      i = close;
      continue;
    }
    out += rep[i];
  }
  return out;
}

}  // namespace

std::span<const NameMap> name_maps() {
  static const NameMap* const kAll[] = {&kLdmVaeMap, &kLdmClipTextMap,
                                        &kDiffusersVaeLegacyAttentionMap, &kLdmUnetMap};
  static const std::array<NameMap, 4> kMaps = {*kAll[0], *kAll[1], *kAll[2], *kAll[3]};
  return kMaps;
}

namespace {

Result<const NameMap*> find_map(std::string_view name) {
  std::string known;
  for (const NameMap& m : name_maps()) {
    if (m.name == name) return &m;
    known += (known.empty() ? "" : ", ") + std::string(m.name);
  }
  return make_error(ErrorCode::kNotFound,
                    "no name map '" + std::string(name) + "' (known: " + known + ")");
}

// "key=value" with a decimal value of at most 12 digits.
Status set_param(const NameMap& map, std::string_view item, std::vector<long long>* values) {
  const size_t eq = item.find('=');
  const std::string_view key = item.substr(0, eq);
  const std::string where = "name map '" + std::string(map.name) + "': ";
  for (size_t i = 0; i < map.params.size(); ++i) {
    const NameMapParam& p = map.params[i];
    if (key != p.name) continue;
    const std::string_view digits =
        eq == std::string_view::npos ? std::string_view{} : item.substr(eq + 1);
    long long v = 0;
    bool ok = !digits.empty() && digits.size() <= 12;
    for (char c : digits) {
      ok = ok && is_digit(c);
      v = v * 10 + (c - '0');
    }
    if (!ok) {
      return make_error(ErrorCode::kInvalidArgument,
                        where + "parameter '" + std::string(item) + "' needs KEY=INTEGER");
    }
    if (v < p.min_value || v > p.max_value) {
      return make_error(ErrorCode::kInvalidArgument,
                        where + p.name + "=" + std::to_string(v) + " is outside [" +
                            std::to_string(p.min_value) + ", " + std::to_string(p.max_value) + "]");
    }
    (*values)[i] = v;
    return {};
  }
  std::string known;
  for (const NameMapParam& p : map.params)
    known += (known.empty() ? "" : ", ") + std::string(p.name);
  return make_error(ErrorCode::kInvalidArgument,
                    where + "unknown parameter '" + std::string(key) +
                        "' (known: " + (known.empty() ? "none" : known) + ")");
}

}  // namespace

Result<NameTable> make_name_table(std::string_view spec) {
  const size_t colon = spec.find(':');
  GRASPRT_ASSIGN_OR_RETURN(const NameMap* map, find_map(spec.substr(0, colon)));
  NameTable table{std::string(spec), {}};
  if (!map->generate) {
    if (colon != std::string_view::npos) {
      return make_error(ErrorCode::kInvalidArgument,
                        "name map '" + std::string(map->name) + "' takes no parameters");
    }
    for (const NameRule& r : map->rules)
      table.rules.push_back({r.pattern, r.replacement, r.squeeze_1x1});
    return table;
  }
  std::vector<long long> values;
  for (const NameMapParam& p : map->params) values.push_back(p.default_value);
  std::string_view rest = colon == std::string_view::npos ? "" : spec.substr(colon + 1);
  while (!rest.empty()) {
    const size_t next = rest.find(':');
    GRASPRT_RETURN_IF_ERROR(set_param(*map, rest.substr(0, next), &values));
    rest = next == std::string_view::npos ? "" : rest.substr(next + 1);
  }
  table.rules = map->generate(values);
  return table;
}

MappedName apply_name_table(const NameTable& table, std::string_view name) {
  MappedName r{std::string(name)};
  for (const Rename& rule : table.rules) {
    std::string_view pat = rule.pattern;
    const bool anchored = !pat.empty() && pat[0] == '^';
    if (anchored) pat.remove_prefix(1);
    const size_t last_start = anchored ? 0 : r.name.size();
    for (size_t pos = 0; pos <= last_start; ++pos) {
      Captures caps;
      const size_t end = match_at(pat, r.name, pos, &caps);
      if (end == std::string_view::npos) continue;
      r.name = r.name.substr(0, pos) + expand(rule.replacement, caps) + r.name.substr(end);
      r.changed = true;
      r.squeeze_1x1 = r.squeeze_1x1 || rule.squeeze_1x1;
      break;
    }
  }
  return r;
}

}  // namespace grasprt::weights
