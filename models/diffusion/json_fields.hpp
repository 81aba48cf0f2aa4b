// Typed, error-reporting reads of optional fields from a diffusers /
// transformers config JSON object. An absent or null key leaves the default;
// a key of the wrong type is kInvalidArgument naming the key.
#pragma once

#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "engine/status.hpp"

namespace grasprt::diffusion {

// Parses `text`; anything but a JSON object is kInvalidArgument with `what`.
Result<nlohmann::json> parse_json_object(const std::string& text, const std::string& what);

class JsonFields {
 public:
  JsonFields(const nlohmann::json& j, std::string what) : j_(j), what_(std::move(what)) {}

  Status get_int(const char* key, int* out) const;
  Status get_double(const char* key, double* out) const;
  Status get_bool(const char* key, bool* out) const;
  Status get_string(const char* key, std::string* out) const;
  Status get_int_list(const char* key, std::vector<int>* out) const;
  Status get_string_list(const char* key, std::vector<std::string>* out) const;
  // An int or a list of ints ("attention_head_dim": 8 or [5, 10, 20, 20]);
  // a scalar is broadcast to `n` entries.
  Status get_int_or_list(const char* key, size_t n, std::vector<int>* out) const;
  bool has(const char* key) const { return j_.contains(key) && !j_[key].is_null(); }

  template <typename E>
  Status get_enum(const char* key, E* out,
                  std::initializer_list<std::pair<const char*, E>> table) const {
    std::string s;
    if (!has(key)) return Status::ok();
    GRASPRT_RETURN_IF_ERROR(get_string(key, &s));
    for (const auto& [name, value] : table) {
      if (s == name) {
        *out = value;
        return Status::ok();
      }
    }
    return make_error(ErrorCode::kInvalidArgument, what_ + ": unknown " + key + " '" + s + "'");
  }

 private:
  Status type_error(const char* key, const char* want) const;
  const nlohmann::json& j_;
  std::string what_;
};

}  // namespace grasprt::diffusion
