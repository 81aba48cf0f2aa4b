// The tokenizer's entries in a weights file's string metadata
// (docs/diffusion.md, "Tokenizer metadata keys"), and the Hugging Face file
// formats a converter reads them from.
#pragma once

#include <map>
#include <memory>
#include <string>
#include <vector>

#include "engine/status.hpp"
#include "models/diffusion/text_tokenizer.hpp"

namespace grasprt::diffusion {

enum class TokenizerKind { kClipBpe, kWordLevel };

// Keys: tokenizer.kind, tokenizer.vocab, tokenizer.merges (BPE only),
// tokenizer.{bos,eos,pad,unk}_token, tokenizer.model_max_length.
std::map<std::string, std::string> tokenizer_metadata(TokenizerKind kind,
                                                      const std::vector<std::string>& vocab,
                                                      const std::vector<std::string>& merges,
                                                      const SpecialTokens& special);

// Builds the tokenizer from those keys. kNotFound names a missing key;
// kInvalidArgument names a malformed one.
Result<std::unique_ptr<TextTokenizer>> tokenizer_from_metadata(
    const std::map<std::string, std::string>& metadata);

// Hugging Face vocab.json ({token: id}) -> tokens in id order. Ids must be
// 0..n-1, each once (kInvalidArgument otherwise).
Result<std::vector<std::string>> vocab_from_hf_json(const std::string& json_text);
// merges.txt -> merge lines (the "#version" line and empty lines dropped).
std::vector<std::string> merges_from_text(const std::string& text);

}  // namespace grasprt::diffusion
