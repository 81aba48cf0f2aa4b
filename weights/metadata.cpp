#include "weights/metadata.hpp"

#include <limits>

namespace grasprt::weights {

MetaType MetaValue::type() const {
  const size_t i = v_.index();
  if (i <= 11) return static_cast<MetaType>(i + 1);
  return MetaType::kArray;
}

MetaType MetaValue::element_type() const {
  const size_t i = v_.index();
  return i >= 12 ? static_cast<MetaType>(i - 11) : MetaType::kInvalid;
}

std::string MetaValue::type_name() const {
  if (type() != MetaType::kArray) return std::string(meta_type_name(type()));
  return "array<" + std::string(meta_type_name(element_type())) + ">";
}

size_t MetaValue::count() const {
  return std::visit(
      [](const auto& x) -> size_t {
        using T = std::decay_t<decltype(x)>;
        if constexpr (requires { x.size(); } && !std::is_same_v<T, std::string>) {
          return x.size();
        } else {
          return 1;
        }
      },
      v_);
}

void Metadata::set(std::string key, MetaValue value) {
  auto it = index_.find(key);
  if (it != index_.end()) {
    entries_[it->second].value = std::move(value);
    return;
  }
  index_.emplace(key, entries_.size());
  entries_.push_back({std::move(key), std::move(value)});
}

const MetaValue* Metadata::find(std::string_view key) const {
  auto it = index_.find(key);
  return it == index_.end() ? nullptr : &entries_[it->second].value;
}

Status Metadata::not_found(std::string_view key) {
  return make_error(ErrorCode::kNotFound, "metadata key '" + std::string(key) + "' not found");
}

Status Metadata::type_mismatch(std::string_view key, const MetaValue& v, std::string_view wanted) {
  return make_error(
      ErrorCode::kInvalidArgument,
      "metadata '" + std::string(key) + "' is " + v.type_name() + ", not " + std::string(wanted));
}

Result<int64_t> Metadata::get_int(std::string_view key) const {
  const MetaValue* v = find(key);
  if (!v) return not_found(key);
  return std::visit(
      [&](const auto& x) -> Result<int64_t> {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
          if constexpr (std::is_same_v<T, uint64_t>) {
            if (x > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
              return make_error(ErrorCode::kOutOfRange, "metadata '" + std::string(key) +
                                                            "' value " + std::to_string(x) +
                                                            " exceeds int64");
            }
          }
          return static_cast<int64_t>(x);
        } else {
          return type_mismatch(key, *v, "an integer");
        }
      },
      v->storage());
}

Result<double> Metadata::get_number(std::string_view key) const {
  const MetaValue* v = find(key);
  if (!v) return not_found(key);
  return std::visit(
      [&](const auto& x) -> Result<double> {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_arithmetic_v<T> && !std::is_same_v<T, bool>) {
          return static_cast<double>(x);
        } else {
          return type_mismatch(key, *v, "a number");
        }
      },
      v->storage());
}

}  // namespace grasprt::weights
