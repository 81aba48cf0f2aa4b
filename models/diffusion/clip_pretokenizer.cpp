#include "models/diffusion/clip_pretokenizer.hpp"

#include "models/diffusion/unicode_tables.hpp"

namespace grasprt::diffusion {

namespace u = unicode;

std::string normalize_prompt(std::string_view text) {
  const std::vector<uint32_t> cps = u::decode_utf8(text);
  std::vector<uint32_t> cleaned;
  cleaned.reserve(cps.size() + 8);
  for (uint32_t c : cps) {
    if (c == 0 || c == 0xFFFD) continue;
    const bool tnr = c == '\t' || c == '\n' || c == '\r';
    if (!tnr && u::is_other(c)) continue;
    if (tnr || c == ' ' || u::is_space_separator(c)) {
      cleaned.push_back(' ');
    } else if (u::is_cjk(c)) {
      cleaned.push_back(' ');
      cleaned.push_back(c);
      cleaned.push_back(' ');
    } else {
      cleaned.push_back(c);
    }
  }
  // Split on Python whitespace, lower-case, join with single spaces.
  std::vector<uint32_t> out;
  out.reserve(cleaned.size());
  bool in_word = false;
  for (uint32_t c : cleaned) {
    if (u::is_py_space(c)) {
      in_word = false;
      continue;
    }
    if (!in_word && !out.empty()) out.push_back(' ');
    in_word = true;
    u::append_lower(c, &out);
  }
  return u::encode_utf8(out);
}

namespace {

uint32_t ascii_lower(uint32_t c) {
  return (c >= 'A' && c <= 'Z') ? c + 32 : c;
}

// Length (in code points) of a case-insensitive ASCII literal match at i, or 0.
size_t match_literal(const std::vector<uint32_t>& s, size_t i, std::string_view lit) {
  if (i + lit.size() > s.size()) return 0;
  for (size_t k = 0; k < lit.size(); ++k)
    if (ascii_lower(s[i + k]) != static_cast<unsigned char>(lit[k])) return 0;
  return lit.size();
}

}  // namespace

std::vector<PreToken> pretokenize(std::string_view normalized) {
  const std::vector<uint32_t> s = u::decode_utf8(normalized);
  // Byte offset of every code point (for the spans).
  // (re-encoded, so invalid input bytes, now U+FFFD, cannot skew them).
  std::vector<size_t> off(s.size() + 1, 0);
  std::string text;
  for (size_t i = 0; i < s.size(); ++i) {
    off[i] = text.size();
    u::append_utf8(s[i], &text);
  }
  off[s.size()] = text.size();
  static constexpr std::string_view kLiterals[] = {
      "<|startoftext|>", "<|endoftext|>", "'s", "'t", "'re", "'ve", "'m", "'ll", "'d"};
  std::vector<PreToken> out;
  size_t i = 0;
  while (i < s.size()) {
    size_t len = 0;
    for (std::string_view lit : kLiterals)
      if ((len = match_literal(s, i, lit)) > 0) break;
    if (len == 0 && u::is_letter(s[i])) {
      len = 1;
      while (i + len < s.size() && u::is_letter(s[i + len])) ++len;
    }
    if (len == 0 && u::is_number(s[i])) len = 1;
    if (len == 0) {
      auto other = [&](uint32_t c) {
        return !u::is_py_space(c) && !u::is_letter(c) && !u::is_number(c);
      };
      while (i + len < s.size() && other(s[i + len])) ++len;
    }
    if (len == 0) {  // whitespace: no alternative matches here
      ++i;
      continue;
    }
    PreToken t;
    t.begin = off[i];
    t.end = off[i + len];
    t.text = text.substr(t.begin, t.end - t.begin);
    out.push_back(std::move(t));
    i += len;
  }
  return out;
}

}  // namespace grasprt::diffusion
