// Unicode character classes and lower-case mapping for the CLIP tokenizer,
// generated from Python's unicodedata (unicode_tables.cpp) so the C++ and the
// Python reference agree on every code point.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace grasprt::diffusion::unicode {

struct CodepointRange {
  uint32_t lo, hi;  // inclusive
};
struct LowerMapping {
  uint32_t from;
  uint32_t to[2];  // str.lower() gives at most 2 code points; 0 = unused
};

extern const char* const kUnicodeVersion;
extern const CodepointRange kLetter[];  // general category L*
extern const size_t kLetterCount;
extern const CodepointRange kNumber[];  // N*
extern const size_t kNumberCount;
extern const CodepointRange kOther[];  // C* (control, format, unassigned, private, surrogate)
extern const size_t kOtherCount;
extern const CodepointRange kSpaceSeparator[];  // Zs
extern const size_t kSpaceSeparatorCount;
extern const CodepointRange kPySpace[];  // Python str.isspace()
extern const size_t kPySpaceCount;
extern const LowerMapping kLower[];  // sorted by `from`
extern const size_t kLowerCount;

bool is_letter(uint32_t cp);
bool is_number(uint32_t cp);
bool is_other(uint32_t cp);
bool is_space_separator(uint32_t cp);
bool is_py_space(uint32_t cp);
bool is_cjk(uint32_t cp);  // BERT's CJK ideograph blocks
// Appends Python's str.lower() of `cp` to `out`.
void append_lower(uint32_t cp, std::vector<uint32_t>* out);

// UTF-8 decoding: invalid bytes decode to U+FFFD (one per bad byte), never
// reading past the end. Encoding writes standard UTF-8.
std::vector<uint32_t> decode_utf8(std::string_view s);
void append_utf8(uint32_t cp, std::string* out);
std::string encode_utf8(const std::vector<uint32_t>& cps);

}  // namespace grasprt::diffusion::unicode
