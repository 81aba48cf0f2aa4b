// Little-endian appends to a byte string: the writing side of ByteCursor.
// The format is little-endian and so is every target we build for (x86-64),
// so a plain memcpy of the value is the encoding.
#pragma once

#include <cstddef>
#include <cstring>
#include <string>
#include <type_traits>

namespace grasprt::weights {

// Appends v's bytes to *out.
template <typename T>
requires std::is_trivially_copyable_v<T>
void put_bytes(std::string* out, T v) {
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out->append(b, sizeof(T));
}

// Overwrites sizeof(T) bytes of *out at `at` (which must already exist) with
// v's bytes: for fields known only after what follows them is written.
template <typename T>
requires std::is_trivially_copyable_v<T>
void patch_bytes(std::string* out, size_t at, T v) {
  std::memcpy(out->data() + at, &v, sizeof(T));
}

}  // namespace grasprt::weights
