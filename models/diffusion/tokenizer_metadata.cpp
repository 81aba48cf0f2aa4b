#include "models/diffusion/tokenizer_metadata.hpp"

#include <nlohmann/json.hpp>
#include <sstream>

namespace grasprt::diffusion {
namespace {

Result<std::string> need(const std::map<std::string, std::string>& m, const std::string& key) {
  auto it = m.find(key);
  if (it == m.end())
    return make_error(ErrorCode::kNotFound, "tokenizer metadata: missing key '" + key + "'");
  return it->second;
}

Result<std::vector<std::string>> string_array(const std::string& text, const std::string& key) {
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_array())
    return make_error(ErrorCode::kInvalidArgument,
                      "tokenizer metadata: '" + key + "' is not a JSON array");
  std::vector<std::string> out;
  out.reserve(j.size());
  for (const auto& e : j) {
    if (!e.is_string())
      return make_error(ErrorCode::kInvalidArgument,
                        "tokenizer metadata: '" + key + "' holds a non-string");
    out.push_back(e.get<std::string>());
  }
  return out;
}

}  // namespace

std::map<std::string, std::string> tokenizer_metadata(TokenizerKind kind,
                                                      const std::vector<std::string>& vocab,
                                                      const std::vector<std::string>& merges,
                                                      const SpecialTokens& s) {
  std::map<std::string, std::string> m;
  m["tokenizer.kind"] = kind == TokenizerKind::kClipBpe ? "clip_bpe" : "word_level";
  m["tokenizer.vocab"] = nlohmann::json(vocab).dump();
  if (kind == TokenizerKind::kClipBpe) m["tokenizer.merges"] = nlohmann::json(merges).dump();
  m["tokenizer.bos_token"] = s.bos;
  m["tokenizer.eos_token"] = s.eos;
  m["tokenizer.pad_token"] = s.pad;
  m["tokenizer.unk_token"] = s.unk;
  m["tokenizer.model_max_length"] = std::to_string(s.max_length);
  return m;
}

Result<std::unique_ptr<TextTokenizer>> tokenizer_from_metadata(
    const std::map<std::string, std::string>& m) {
  GRASPRT_ASSIGN_OR_RETURN(const std::string kind, need(m, "tokenizer.kind"));
  if (kind != "clip_bpe" && kind != "word_level")
    return make_error(ErrorCode::kInvalidArgument,
                      "tokenizer metadata: unknown tokenizer.kind '" + kind + "'");
  SpecialTokens s;
  GRASPRT_ASSIGN_OR_RETURN(s.bos, need(m, "tokenizer.bos_token"));
  GRASPRT_ASSIGN_OR_RETURN(s.eos, need(m, "tokenizer.eos_token"));
  GRASPRT_ASSIGN_OR_RETURN(s.pad, need(m, "tokenizer.pad_token"));
  GRASPRT_ASSIGN_OR_RETURN(s.unk, need(m, "tokenizer.unk_token"));
  GRASPRT_ASSIGN_OR_RETURN(const std::string len, need(m, "tokenizer.model_max_length"));
  try {
    size_t used = 0;
    s.max_length = std::stoi(len, &used);
    if (used != len.size()) throw std::invalid_argument(len);
  } catch (const std::exception&) {
    return make_error(ErrorCode::kInvalidArgument,
                      "tokenizer metadata: model_max_length '" + len + "' is not an integer");
  }
  GRASPRT_ASSIGN_OR_RETURN(const std::string vtext, need(m, "tokenizer.vocab"));
  GRASPRT_ASSIGN_OR_RETURN(const auto vocab, string_array(vtext, "tokenizer.vocab"));
  if (kind == "word_level") return make_word_tokenizer(vocab, s);
  GRASPRT_ASSIGN_OR_RETURN(const std::string mtext, need(m, "tokenizer.merges"));
  GRASPRT_ASSIGN_OR_RETURN(const auto merges, string_array(mtext, "tokenizer.merges"));
  return make_bpe_tokenizer(vocab, merges, s);
}

Result<std::vector<std::string>> vocab_from_hf_json(const std::string& json_text) {
  nlohmann::json j = nlohmann::json::parse(json_text, nullptr, false);
  if (j.is_discarded() || !j.is_object())
    return make_error(ErrorCode::kInvalidArgument, "vocab.json: not a JSON object");
  std::vector<std::string> out(j.size());
  std::vector<bool> seen(j.size(), false);
  for (auto it = j.begin(); it != j.end(); ++it) {
    if (!it.value().is_number_integer())
      return make_error(ErrorCode::kInvalidArgument,
                        "vocab.json: id of '" + it.key() + "' is not an integer");
    const auto id = it.value().get<int64_t>();
    if (id < 0 || static_cast<size_t>(id) >= out.size() || seen[static_cast<size_t>(id)])
      return make_error(ErrorCode::kInvalidArgument,
                        "vocab.json: ids must be 0..n-1 without repeats (token '" + it.key() +
                            "' has " + std::to_string(id) + ")");
    seen[static_cast<size_t>(id)] = true;
    out[static_cast<size_t>(id)] = it.key();
  }
  return out;
}

std::vector<std::string> merges_from_text(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  std::string line;
  bool first = true;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (first && line.rfind("#version", 0) == 0) {
      first = false;
      continue;
    }
    first = false;
    if (!line.empty()) out.push_back(line);
  }
  return out;
}

}  // namespace grasprt::diffusion
