#include "weights/config_json.hpp"

#include <limits>
#include <nlohmann/json.hpp>

#include "weights/format.hpp"

namespace grasprt::weights {
namespace {

using nlohmann::json;

MetaValue array_value(const json& a) {
  bool all_bool = true, all_int = true, all_num = true, all_str = true;
  for (const auto& e : a) {
    all_bool = all_bool && e.is_boolean();
    all_int = all_int && e.is_number_integer() &&
              !(e.is_number_unsigned() &&
                e.get<uint64_t>() > uint64_t(std::numeric_limits<int64_t>::max()));
    all_num = all_num && e.is_number();
    all_str = all_str && e.is_string();
  }
  if (all_int) {
    std::vector<int64_t> v;
    for (const auto& e : a) v.push_back(e.get<int64_t>());
    return v;
  }
  if (all_bool) {
    std::vector<bool> v;
    for (const auto& e : a) v.push_back(e.get<bool>());
    return v;
  }
  if (all_num) {
    std::vector<double> v;
    for (const auto& e : a) v.push_back(e.get<double>());
    return v;
  }
  if (all_str) {
    std::vector<std::string> v;
    for (const auto& e : a) v.push_back(e.get<std::string>());
    return v;
  }
  return a.dump();
}

MetaValue scalar_value(const json& v) {
  if (v.is_boolean()) return v.get<bool>();
  if (v.is_number_unsigned()) {
    const auto u = v.get<uint64_t>();
    if (u > uint64_t(std::numeric_limits<int64_t>::max())) return u;
    return static_cast<int64_t>(u);
  }
  if (v.is_number_integer()) return v.get<int64_t>();
  if (v.is_number_float()) return v.get<double>();
  if (v.is_string()) return v.get<std::string>();
  if (v.is_array()) return array_value(v);
  return v.dump();  // null
}

Status flatten(const json& obj, const std::string& prefix, Metadata* out,
               const std::string& source) {
  for (const auto& [k, v] : obj.items()) {
    const std::string key = prefix + k;
    bool ok = !k.empty() && key.size() <= kMaxKeyBytes;
    for (char c : key)
      ok = ok && static_cast<unsigned char>(c) >= 0x21 && static_cast<unsigned char>(c) <= 0x7e;
    if (!ok) {
      return make_error(ErrorCode::kInvalidArgument,
                        "'" + source + "': config key '" + key + "' cannot be a metadata key");
    }
    if (v.is_object()) {
      GRASPRT_RETURN_IF_ERROR(flatten(v, key + ".", out, source));
    } else {
      out->set(key, scalar_value(v));
    }
  }
  return Status::ok();
}

}  // namespace

Status embed_json_config(std::string_view json_text, const std::string& prefix, Metadata* out,
                         const std::string& source) {
  json j = json::parse(json_text.begin(), json_text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return make_error(ErrorCode::kCorruptFile, "'" + source + "' is not a JSON object");
  }
  return flatten(j, prefix, out, source);
}

}  // namespace grasprt::weights
