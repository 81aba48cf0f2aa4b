// The text front end shared by the CLIP BPE and word-level tokenizers.
//
// 1. normalize_prompt: transformers' CLIPTokenizer path without ftfy
//    (BasicTokenizer(strip_accents=False, do_split_on_punc=False)): drop
//    U+0000, U+FFFD and every category-C code point except \t \n \r; map
//    \t \n \r and Zs to ' '; put spaces around CJK ideographs; split on
//    Python whitespace; lower-case each piece (Python's str.lower()); join
//    with single spaces. Invalid UTF-8 bytes decode to U+FFFD and so drop.
//    Not done: NFC normalisation (inputs are taken as already NFC) and
//    ftfy's mojibake repair.
// 2. pretokenize: CLIP's pattern, leftmost alternative first, case-insensitive:
//      <|startoftext|> | <|endoftext|> | 's|'t|'re|'ve|'m|'ll|'d
//      | [\p{L}]+ | [\p{N}] | [^\s\p{L}\p{N}]+
//    Characters that match nothing (whitespace) are skipped.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace grasprt::diffusion {

std::string normalize_prompt(std::string_view text);

struct PreToken {
  std::string text;  // UTF-8
  size_t begin = 0;  // byte offsets into the normalized text
  size_t end = 0;
};
std::vector<PreToken> pretokenize(std::string_view normalized);

}  // namespace grasprt::diffusion
