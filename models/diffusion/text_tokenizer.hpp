// Prompt -> token ids for the text encoder: CLIP byte-level BPE or a
// word-level vocabulary, with BOS/EOS, padding and truncation to
// max_length (77 for CLIP), and the token -> word map the instruction parser
// needs to find the key-word tokens (the set S of the text attention loss).
// Tokenizing stops once the window is full and words are cut at 4096 bytes,
// so hostile prompts cost linear time; ids inside the window are unchanged.
//
// Vocabularies travel in the weights file's metadata (docs/diffusion.md,
// "Tokenizer metadata"); here they come in as string lists.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "engine/status.hpp"

namespace grasprt::diffusion {

struct PromptTokens {
  std::vector<int32_t> ids;        // exactly max_length ids: BOS, tokens, EOS, pad...
  int num_tokens = 0;              // BOS .. EOS inclusive (before padding)
  std::vector<std::string> words;  // the pre-tokens (normalized text pieces), in order
  std::vector<int> token_word;     // per id: index into `words`; -1 for BOS/EOS/pad
  bool truncated = false;          // over-long prompt: tokens beyond max_length - 2 dropped
  std::string warning;             // set when truncated (names the dropped text)
  std::vector<std::string>
      unknown_words;  // word-level only: words mapped to unk (within the window)
};

struct SpecialTokens {
  std::string bos = "<|startoftext|>";
  std::string eos = "<|endoftext|>";
  std::string pad = "<|endoftext|>";  // SD 1.x pads with EOS; SD 2.x with "!"
  std::string unk = "<|endoftext|>";
  int max_length = 77;
};

class TextTokenizer {
 public:
  virtual ~TextTokenizer() = default;
  // kInvalidArgument for an empty (or all-whitespace/control) prompt; use
  // encode_unconditional() for the empty CFG branch.
  virtual Result<PromptTokens> encode(std::string_view prompt) const = 0;
  // The "" prompt: BOS, EOS, padding (diffusers' negative prompt default).
  virtual PromptTokens encode_unconditional() const = 0;
  virtual int vocab_size() const = 0;
  // id -> token string; "" if out of range.
  virtual std::string token(int32_t id) const = 0;
};

// Byte-level BPE exactly as OpenAI CLIP / transformers CLIPTokenizer.
// vocab: token strings in id order (byte-level unicode alphabet, "</w>"
// word ends); merges: "first second" in rank order (a leading "#version"
// line is skipped). Every special token must be in vocab. Errors:
// kInvalidArgument (duplicate token, malformed merge), kNotFound (special
// token missing from the vocabulary).
Result<std::unique_ptr<TextTokenizer>> make_bpe_tokenizer(const std::vector<std::string>& vocab,
                                                          const std::vector<std::string>& merges,
                                                          const SpecialTokens& special = {});

// Word-level: each pre-token is looked up whole (after the same
// normalization); unknown words map to the unk token and are reported in
// PromptTokens::unknown_words.
Result<std::unique_ptr<TextTokenizer>> make_word_tokenizer(const std::vector<std::string>& vocab,
                                                           const SpecialTokens& special);

// GPT-2 / CLIP byte -> printable code point table (bytes_to_unicode).
uint32_t byte_to_unicode(uint8_t b);

}  // namespace grasprt::diffusion
