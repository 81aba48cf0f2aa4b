#include "models/diffusion/text_tokenizer.hpp"

#include <algorithm>
#include <array>
#include <climits>
#include <unordered_map>

#include "models/diffusion/clip_pretokenizer.hpp"
#include "models/diffusion/unicode_tables.hpp"

namespace grasprt::diffusion {
namespace {

const std::array<uint32_t, 256>& byte_table() {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    std::array<bool, 256> direct{};
    for (int b = '!'; b <= '~'; ++b) direct[static_cast<size_t>(b)] = true;
    for (int b = 0xA1; b <= 0xAC; ++b) direct[static_cast<size_t>(b)] = true;
    for (int b = 0xAE; b <= 0xFF; ++b) direct[static_cast<size_t>(b)] = true;
    uint32_t n = 0;
    for (int b = 0; b < 256; ++b)
      t[static_cast<size_t>(b)] =
          direct[static_cast<size_t>(b)] ? static_cast<uint32_t>(b) : 256 + n++;
    return t;
  }();
  return table;
}

// Longest word tokenized; longer ones are cut (they overflow the window anyway).
constexpr size_t kMaxWordBytes = 4096;

// Common parts: vocab map, specials, the padding/truncation frame.
class TokenizerBase : public TextTokenizer {
 public:
  int vocab_size() const override { return static_cast<int>(vocab_.size()); }
  std::string token(int32_t id) const override {
    return id >= 0 && static_cast<size_t>(id) < vocab_.size() ? vocab_[static_cast<size_t>(id)]
                                                              : std::string();
  }

  Result<PromptTokens> encode(std::string_view prompt) const override {
    const std::string norm = normalize_prompt(prompt);
    std::vector<PreToken> words = pretokenize(norm);
    if (words.empty())
      return make_error(ErrorCode::kInvalidArgument,
                        "empty prompt: the instruction has no words after cleaning");
    PromptTokens out;
    std::vector<int32_t> body;
    std::vector<int> body_word;
    const size_t room = static_cast<size_t>(special_.max_length - 2);
    // Tokens past the window are dropped, so tokenizing stops once it is
    // full (bounded work on hostile prompts); a word is cut at kMaxWordBytes.
    for (size_t w = 0; w < words.size() && body.size() <= room; ++w) {
      const std::string& text = words[w].text;
      tokenize_word(text.size() > kMaxWordBytes ? text.substr(0, kMaxWordBytes) : text, &body,
                    &out);
      body_word.resize(body.size(), static_cast<int>(w));
    }
    for (auto& w : words) out.words.push_back(std::move(w.text));
    if (body.size() > room) {
      out.truncated = true;
      const size_t first_dropped_word = static_cast<size_t>(body_word[room]);
      std::string dropped;
      for (size_t w = first_dropped_word; w < out.words.size() && dropped.size() < 200; ++w)
        dropped += (dropped.empty() ? "" : " ") + out.words[w];
      if (dropped.size() > 200) dropped = dropped.substr(0, 200) + "...";
      out.warning = "prompt truncated to " + std::to_string(special_.max_length) +
                    " tokens (CLIP's limit); dropped from word " +
                    std::to_string(first_dropped_word) + " on: \"" + dropped + "\"";
      body.resize(room);
      body_word.resize(room);
    }
    frame(body, body_word, &out);
    return out;
  }

  PromptTokens encode_unconditional() const override {
    PromptTokens out;
    frame({}, {}, &out);
    return out;
  }

 protected:
  Status init(const std::vector<std::string>& vocab, const SpecialTokens& special) {
    if (special.max_length < 2)
      return make_error(ErrorCode::kInvalidArgument, "tokenizer: max_length must be >= 2");
    vocab_ = vocab;
    for (size_t i = 0; i < vocab.size(); ++i) {
      if (!ids_.emplace(vocab[i], static_cast<int32_t>(i)).second)
        return make_error(
            ErrorCode::kInvalidArgument,
            "tokenizer: duplicate vocabulary entry '" + vocab[i] + "' at id " + std::to_string(i));
    }
    special_ = special;
    GRASPRT_ASSIGN_OR_RETURN(bos_, special_id(special.bos, "bos"));
    GRASPRT_ASSIGN_OR_RETURN(eos_, special_id(special.eos, "eos"));
    GRASPRT_ASSIGN_OR_RETURN(pad_, special_id(special.pad, "pad"));
    GRASPRT_ASSIGN_OR_RETURN(unk_, special_id(special.unk, "unk"));
    return Status::ok();
  }

  Result<int32_t> special_id(const std::string& tok, const char* role) const {
    auto it = ids_.find(tok);
    if (it == ids_.end())
      return make_error(ErrorCode::kNotFound, std::string("tokenizer: ") + role + " token '" + tok +
                                                  "' is not in the vocabulary");
    return it->second;
  }

  int32_t lookup(const std::string& tok) const {
    auto it = ids_.find(tok);
    return it == ids_.end() ? -1 : it->second;
  }

  // Appends the ids of one pre-token.
  virtual void tokenize_word(const std::string& word, std::vector<int32_t>* ids,
                             PromptTokens* out) const = 0;

  std::vector<std::string> vocab_;
  std::unordered_map<std::string, int32_t> ids_;
  SpecialTokens special_;
  int32_t bos_ = 0, eos_ = 0, pad_ = 0, unk_ = 0;

 private:
  void frame(const std::vector<int32_t>& body, const std::vector<int>& body_word,
             PromptTokens* out) const {
    out->ids.clear();
    out->token_word.clear();
    out->ids.push_back(bos_);
    out->token_word.push_back(-1);
    out->ids.insert(out->ids.end(), body.begin(), body.end());
    out->token_word.insert(out->token_word.end(), body_word.begin(), body_word.end());
    out->ids.push_back(eos_);
    out->token_word.push_back(-1);
    out->num_tokens = static_cast<int>(out->ids.size());
    out->ids.resize(static_cast<size_t>(special_.max_length), pad_);
    out->token_word.resize(static_cast<size_t>(special_.max_length), -1);
  }
};

class BpeTokenizer final : public TokenizerBase {
 public:
  Status init_bpe(const std::vector<std::string>& vocab, const std::vector<std::string>& merges,
                  const SpecialTokens& special) {
    GRASPRT_RETURN_IF_ERROR(init(vocab, special));
    int rank = 0;
    for (size_t i = 0; i < merges.size(); ++i) {
      const std::string& m = merges[i];
      if (i == 0 && m.rfind("#version", 0) == 0) continue;
      if (m.empty()) continue;
      const size_t sp = m.find(' ');
      if (sp == std::string::npos || sp == 0 || sp + 1 >= m.size() ||
          m.find(' ', sp + 1) != std::string::npos)
        return make_error(ErrorCode::kInvalidArgument, "tokenizer: merge " + std::to_string(i) +
                                                           " '" + m + "' is not 'first second'");
      ranks_.emplace(m, rank++);  // first occurrence keeps the better rank
    }
    for (int b = 0; b < 256; ++b) {
      std::string s;
      unicode::append_utf8(byte_to_unicode(static_cast<uint8_t>(b)), &s);
      byte_symbol_[static_cast<size_t>(b)] = s;
    }
    return Status::ok();
  }

 private:
  void tokenize_word(const std::string& word, std::vector<int32_t>* ids,
                     PromptTokens* /*out*/) const override {
    if (word == special_.bos || word == special_.eos) {  // CLIP's pattern keeps them whole
      const int32_t id = lookup(word);
      if (id >= 0) {
        ids->push_back(id);
        return;
      }
    }
    std::vector<std::string> sym;
    for (unsigned char c : word) sym.push_back(byte_symbol_[c]);
    if (sym.empty()) return;
    sym.back() += "</w>";
    std::string key;
    while (sym.size() > 1) {
      int best = INT_MAX;
      size_t best_i = 0;
      for (size_t i = 0; i + 1 < sym.size(); ++i) {
        key = sym[i] + " " + sym[i + 1];
        auto it = ranks_.find(key);
        if (it != ranks_.end() && it->second < best) best = it->second, best_i = i;
      }
      if (best == INT_MAX) break;
      const std::string first = sym[best_i], second = sym[best_i + 1];
      std::vector<std::string> merged;
      merged.reserve(sym.size());
      for (size_t i = 0; i < sym.size();) {
        if (i + 1 < sym.size() && sym[i] == first && sym[i + 1] == second) {
          merged.push_back(first + second);
          i += 2;
        } else {
          merged.push_back(sym[i]);
          ++i;
        }
      }
      sym.swap(merged);
    }
    for (const auto& s : sym) {
      const int32_t id = lookup(s);
      ids->push_back(id >= 0 ? id : unk_);  // transformers: encoder.get(token, unk)
    }
  }

  std::unordered_map<std::string, int> ranks_;
  std::array<std::string, 256> byte_symbol_;
};

class WordTokenizer final : public TokenizerBase {
 public:
  using TokenizerBase::init;

 private:
  void tokenize_word(const std::string& word, std::vector<int32_t>* ids,
                     PromptTokens* out) const override {
    const int32_t id = lookup(word);
    if (id >= 0) {
      ids->push_back(id);
      return;
    }
    ids->push_back(unk_);
    out->unknown_words.push_back(word);
  }
};

}  // namespace

uint32_t byte_to_unicode(uint8_t b) {
  return byte_table()[b];
}

Result<std::unique_ptr<TextTokenizer>> make_bpe_tokenizer(const std::vector<std::string>& vocab,
                                                          const std::vector<std::string>& merges,
                                                          const SpecialTokens& special) {
  auto t = std::make_unique<BpeTokenizer>();
  GRASPRT_RETURN_IF_ERROR(t->init_bpe(vocab, merges, special));
  return std::unique_ptr<TextTokenizer>(std::move(t));
}

Result<std::unique_ptr<TextTokenizer>> make_word_tokenizer(const std::vector<std::string>& vocab,
                                                           const SpecialTokens& special) {
  auto t = std::make_unique<WordTokenizer>();
  GRASPRT_RETURN_IF_ERROR(t->init(vocab, special));
  return std::unique_ptr<TextTokenizer>(std::move(t));
}

}  // namespace grasprt::diffusion
