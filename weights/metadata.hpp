// Typed metadata of a .grw file: model config, tokenizer tables, provenance
// (docs/weights-format.md section 4).
//
// Accessors are exact: asking for an f32 that is stored as f64 fails with
// kInvalidArgument naming the key and both types, rather than reinterpreting
// bytes. get_int / get_number are the two deliberate conveniences.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "engine/status.hpp"
#include "weights/format.hpp"

namespace grasprt::weights {

class MetaValue {
 public:
  // Alternative i (0..10) is the scalar of MetaType i+1, 11 is a string, and
  // 12..23 are arrays of MetaType (i-11).
  using Storage = std::variant<uint8_t, int8_t, uint16_t, int16_t, uint32_t, int32_t, uint64_t,
                               int64_t, float, double, bool, std::string, std::vector<uint8_t>,
                               std::vector<int8_t>, std::vector<uint16_t>, std::vector<int16_t>,
                               std::vector<uint32_t>, std::vector<int32_t>, std::vector<uint64_t>,
                               std::vector<int64_t>, std::vector<float>, std::vector<double>,
                               std::vector<bool>, std::vector<std::string>>;

  MetaValue() : v_(uint8_t{0}) {}
  template <typename T>
  requires std::is_constructible_v<Storage, T> &&
      (!std::is_same_v<std::decay_t<T>, const char*>)MetaValue(T v)
      : v_(std::move(v)) {}  // NOLINT: implicit by design
  MetaValue(const char* s) : v_(std::string(s)) {}

  MetaType type() const;
  // For arrays: the element type; kInvalid otherwise.
  MetaType element_type() const;
  // "u32", "string", "array<f32>" for messages.
  std::string type_name() const;
  // Number of array elements (1 for scalars and strings).
  size_t count() const;

  const Storage& storage() const { return v_; }
  template <typename T>
  const T* get_if() const {
    return std::get_if<T>(&v_);
  }

  friend bool operator==(const MetaValue& a, const MetaValue& b) { return a.v_ == b.v_; }

 private:
  Storage v_;
};

class Metadata {
 public:
  struct Entry {
    std::string key;
    MetaValue value;
  };

  // Replaces an existing key (keeping its position) or appends.
  void set(std::string key, MetaValue value);
  bool contains(std::string_view key) const { return index_.find(key) != index_.end(); }
  const MetaValue* find(std::string_view key) const;
  const std::vector<Entry>& entries() const { return entries_; }
  size_t size() const { return entries_.size(); }

  // Exact-type access: T is one of MetaValue's alternatives (e.g. uint32_t,
  // std::string, std::vector<int64_t>). kNotFound if absent, kInvalidArgument
  // if stored with another type.
  template <typename T>
  Result<T> get(std::string_view key) const {
    const MetaValue* v = find(key);
    if (!v) return not_found(key);
    if (const T* p = v->get_if<T>()) return *p;
    return type_mismatch(key, *v, MetaValue(T{}).type_name());
  }
  // Any integer scalar whose value fits in int64.
  Result<int64_t> get_int(std::string_view key) const;
  // Any integer or float scalar, as double.
  Result<double> get_number(std::string_view key) const;

 private:
  static Status not_found(std::string_view key);
  static Status type_mismatch(std::string_view key, const MetaValue& v, std::string_view wanted);

  std::vector<Entry> entries_;
  std::map<std::string, size_t, std::less<>> index_;
};

}  // namespace grasprt::weights
