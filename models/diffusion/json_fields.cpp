#include "models/diffusion/json_fields.hpp"

#include <cmath>
#include <limits>

namespace grasprt::diffusion {

Result<nlohmann::json> parse_json_object(const std::string& text, const std::string& what) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) return make_error(ErrorCode::kInvalidArgument, what + ": not valid JSON");
  if (!j.is_object())
    return make_error(ErrorCode::kInvalidArgument, what + ": JSON is not an object");
  return j;
}

Status JsonFields::type_error(const char* key, const char* want) const {
  return make_error(ErrorCode::kInvalidArgument, what_ + ": '" + key + "' must be " + want);
}

static bool as_int(const nlohmann::json& v, int* out) {
  if (v.is_number_integer()) {
    const auto x = v.get<int64_t>();
    if (x < std::numeric_limits<int>::min() || x > std::numeric_limits<int>::max()) return false;
    *out = static_cast<int>(x);
    return true;
  }
  if (v.is_number_float()) {  // diffusers configs sometimes write 1.0 for ints
    const double d = v.get<double>();
    if (std::floor(d) != d || std::fabs(d) > 1e9) return false;
    *out = static_cast<int>(d);
    return true;
  }
  return false;
}

Status JsonFields::get_int(const char* key, int* out) const {
  if (!has(key)) return Status::ok();
  if (!as_int(j_[key], out)) return type_error(key, "an integer");
  return Status::ok();
}

Status JsonFields::get_double(const char* key, double* out) const {
  if (!has(key)) return Status::ok();
  if (!j_[key].is_number()) return type_error(key, "a number");
  *out = j_[key].get<double>();
  if (!std::isfinite(*out)) return type_error(key, "finite");
  return Status::ok();
}

Status JsonFields::get_bool(const char* key, bool* out) const {
  if (!has(key)) return Status::ok();
  if (!j_[key].is_boolean()) return type_error(key, "true or false");
  *out = j_[key].get<bool>();
  return Status::ok();
}

Status JsonFields::get_string(const char* key, std::string* out) const {
  if (!has(key)) return Status::ok();
  if (!j_[key].is_string()) return type_error(key, "a string");
  *out = j_[key].get<std::string>();
  return Status::ok();
}

Status JsonFields::get_int_list(const char* key, std::vector<int>* out) const {
  if (!has(key)) return Status::ok();
  if (!j_[key].is_array()) return type_error(key, "a list of integers");
  std::vector<int> v;
  for (const auto& e : j_[key]) {
    int x = 0;
    if (!as_int(e, &x)) return type_error(key, "a list of integers");
    v.push_back(x);
  }
  *out = std::move(v);
  return Status::ok();
}

Status JsonFields::get_string_list(const char* key, std::vector<std::string>* out) const {
  if (!has(key)) return Status::ok();
  if (!j_[key].is_array()) return type_error(key, "a list of strings");
  std::vector<std::string> v;
  for (const auto& e : j_[key]) {
    if (!e.is_string()) return type_error(key, "a list of strings");
    v.push_back(e.get<std::string>());
  }
  *out = std::move(v);
  return Status::ok();
}

Status JsonFields::get_int_or_list(const char* key, size_t n, std::vector<int>* out) const {
  if (!has(key)) return Status::ok();
  int x = 0;
  if (as_int(j_[key], &x)) {
    out->assign(n, x);
    return Status::ok();
  }
  return get_int_list(key, out);
}

}  // namespace grasprt::diffusion
