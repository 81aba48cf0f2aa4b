#include "models/diffusion/instruction_parser.hpp"

#include <algorithm>
#include <functional>
#include <optional>

#include "models/diffusion/clip_pretokenizer.hpp"
#include "models/diffusion/unicode_tables.hpp"

namespace grasprt::diffusion {
namespace {

bool has_alnum(const std::string& w) {
  for (uint32_t c : unicode::decode_utf8(w))
    if (unicode::is_letter(c) || unicode::is_number(c)) return true;
  return false;
}

// Normalized words of a phrase, punctuation dropped ("Upper-Left" -> upper, left).
std::vector<std::string> phrase_words(const std::string& phrase) {
  std::vector<std::string> out;
  for (auto& p : pretokenize(normalize_prompt(phrase)))
    if (has_alnum(p.text)) out.push_back(p.text);
  return out;
}

struct Item {
  bool is_slot = false;
  Slot slot = Slot::kObject;
  std::vector<Slot> pair;  // template 5: a span holding two slots
  std::string word;
};

std::vector<Item> compile_template(const std::string& t) {
  std::vector<Item> out;
  size_t pos = 0;
  while (pos < t.size()) {
    const size_t lt = t.find('<', pos);
    const size_t gt = lt == std::string::npos ? std::string::npos : t.find('>', lt);
    const std::string literal = t.substr(pos, (gt == std::string::npos ? t.size() : lt) - pos);
    for (auto& w : phrase_words(literal)) out.push_back({false, Slot::kObject, {}, w});
    if (gt == std::string::npos) break;
    const std::string n = t.substr(lt + 1, gt - lt - 1);
    const Slot s = n == "object"     ? Slot::kObject
                   : n == "task"     ? Slot::kTask
                   : n == "position" ? Slot::kPosition
                                     : Slot::kOrientation;
    if (!out.empty() && out.back().is_slot) {  // adjacent slots share one span
      out.back().pair = {out.back().slot, s};
    } else {
      Item it;
      it.is_slot = true;
      it.slot = s;
      out.push_back(it);
    }
    pos = gt + 1;
  }
  return out;
}

// Backtracking match of template items against words[w..]; spans[k] = [b, e).
// `budget` bounds the work on hostile prompts ("the the the ..."): when it
// runs out the template counts as not matching and free-text look-up runs.
bool match(const std::vector<Item>& items, size_t k, const std::vector<std::string>& words,
           size_t w, std::vector<std::pair<size_t, size_t>>* spans, long* budget) {
  if (--*budget < 0) return false;
  if (k == items.size()) return w == words.size();
  const Item& it = items[k];
  if (!it.is_slot) {
    if (w < words.size() && words[w] == it.word)
      return match(items, k + 1, words, w + 1, spans, budget);
    return false;
  }
  const size_t min_len = it.pair.empty() ? 1 : 2;
  for (size_t e = w + min_len; e <= words.size(); ++e) {
    spans->push_back({w, e});
    if (match(items, k + 1, words, e, spans, budget)) return true;
    spans->pop_back();
  }
  return false;
}

using Phrases = std::vector<std::pair<Slot, std::vector<std::string>>>;

Phrases vocab_phrases(const InstructionVocabulary& v) {
  Phrases p;
  auto add = [&](Slot s, const std::vector<std::string>& list) {
    for (const auto& x : list) {
      auto w = phrase_words(x);
      if (!w.empty()) p.push_back({s, w});
    }
  };
  add(Slot::kObject, v.objects);
  add(Slot::kTask, v.tasks);
  add(Slot::kPosition, v.positions);
  add(Slot::kOrientation, v.orientations);
  std::stable_sort(p.begin(), p.end(),
                   [](const auto& a, const auto& b) { return a.second.size() > b.second.size(); });
  return p;
}

bool phrase_at(const std::vector<std::string>& words, size_t i,
               const std::vector<std::string>& ph) {
  if (i + ph.size() > words.size()) return false;
  for (size_t k = 0; k < ph.size(); ++k)
    if (words[i + k] != ph[k]) return false;
  return true;
}

}  // namespace

const char* to_string(Slot s) {
  switch (s) {
    case Slot::kObject:
      return "object";
    case Slot::kTask:
      return "task";
    case Slot::kPosition:
      return "position";
    case Slot::kOrientation:
      return "orientation";
  }
  return "?";
}

InstructionVocabulary InstructionVocabulary::table_one() {
  InstructionVocabulary v;
  v.objects = {"mug", "bottle", "bowl", "knife"};
  v.tasks = {"pour water", "wrap-grasp", "grasp", "open", "handing", "cutting", "stab"};
  v.positions = {"wall", "handle", "body", "opening"};
  v.orientations = {"left",        "upper-left", "upper",       "front",
                    "back",        "right",      "upper-right", "front-left",
                    "front-right", "back-right", "lower-left",  "lower-right"};
  return v;
}

const std::vector<std::string>& instruction_templates() {
  static const std::vector<std::string> t = {
      "Ensure that the <object> is grasped from the <position> in the <orientation> to perform the "
      "<task>.",
      "To carry out the <task>, please grasp the <object> from the <position> at the specified "
      "<orientation>.",
      "For the <task>, ensure the <object> can be picked up from the <position> within that "
      "<orientation>.",
      "To execute the <task>, secure the <object> by grasping it from the <position> in the given "
      "<orientation>.",
      "Please grasp the <object> to <task>, ensuring that it can be grasped from the <position> "
      "<orientation>.",
  };
  return t;
}

Result<ParsedInstruction> parse_instruction(const PromptTokens& tokens,
                                            const InstructionVocabulary& vocab) {
  for (int w : tokens.token_word)
    if (w < -1 || w >= static_cast<int>(tokens.words.size()))
      return make_error(ErrorCode::kInvalidArgument,
                        "instruction parser: token_word index outside the word list");
  // Content words (punctuation dropped), with their indices in tokens.words.
  std::vector<std::string> words;
  std::vector<int> widx;
  for (size_t i = 0; i < tokens.words.size(); ++i)
    if (has_alnum(tokens.words[i])) {
      words.push_back(tokens.words[i]);
      widx.push_back(static_cast<int>(i));
    }
  const Phrases phrases = vocab_phrases(vocab);

  ParsedInstruction out;
  std::vector<std::optional<std::pair<size_t, size_t>>> slot_span(4);  // in `words`
  const auto& templates = instruction_templates();
  for (size_t t = 0; t < templates.size() && out.template_id == 0; ++t) {
    const std::vector<Item> items = compile_template(templates[t]);
    std::vector<std::pair<size_t, size_t>> spans;
    long budget = 200000;
    if (!match(items, 0, words, 0, &spans, &budget)) continue;
    out.template_id = static_cast<int>(t + 1);
    size_t si = 0;
    for (const Item& it : items) {
      if (!it.is_slot) continue;
      const auto [b, e] = spans[si++];
      if (it.pair.empty()) {
        slot_span[static_cast<size_t>(it.slot)] = std::make_pair(b, e);
        continue;
      }
      // Shared span: orientation phrase at the end or at the start splits it.
      size_t split = 0;
      bool orientation_first = false;
      for (const auto& [s, ph] : phrases) {
        if (s != Slot::kOrientation || ph.size() >= e - b) continue;
        if (phrase_at(words, e - ph.size(), ph)) {
          split = e - ph.size();
          break;
        }
        if (phrase_at(words, b, ph)) {
          split = b + ph.size();
          orientation_first = true;
          break;
        }
      }
      if (split == 0) {  // no orientation word: the span is the position
        slot_span[static_cast<size_t>(Slot::kPosition)] = std::make_pair(b, e);
      } else if (orientation_first) {
        slot_span[static_cast<size_t>(Slot::kOrientation)] = std::make_pair(b, split);
        slot_span[static_cast<size_t>(Slot::kPosition)] = std::make_pair(split, e);
      } else {
        slot_span[static_cast<size_t>(Slot::kPosition)] = std::make_pair(b, split);
        slot_span[static_cast<size_t>(Slot::kOrientation)] = std::make_pair(split, e);
      }
    }
  }
  if (out.template_id == 0) {  // free text: vocabulary look-up
    for (size_t i = 0; i < words.size();) {
      bool hit = false;
      for (const auto& [s, ph] : phrases) {
        if (!phrase_at(words, i, ph)) continue;
        const bool verb = s == Slot::kTask && ph.size() == 1 && ph[0] == "grasp" &&
                          i + 1 < words.size() &&
                          (words[i + 1] == "the" || words[i + 1] == "it" || words[i + 1] == "a");
        if (verb) continue;
        auto& span = slot_span[static_cast<size_t>(s)];
        if (!span) span = std::make_pair(i, i + ph.size());  // first mention wins
        i += ph.size();
        hit = true;
        break;
      }
      if (!hit) ++i;
    }
  }
  for (int s = 0; s < 4; ++s) {
    const auto& span = slot_span[static_cast<size_t>(s)];
    if (!span) {
      out.missing.push_back(static_cast<Slot>(s));
      continue;
    }
    SlotMatch m;
    m.slot = static_cast<Slot>(s);
    for (size_t k = span->first; k < span->second; ++k) {
      m.text += (m.text.empty() ? "" : " ") + words[k];
      m.word_indices.push_back(widx[k]);
    }
    for (size_t p = 1; p + 1 < static_cast<size_t>(tokens.num_tokens); ++p)
      if (std::find(m.word_indices.begin(), m.word_indices.end(), tokens.token_word[p]) !=
          m.word_indices.end())
        m.token_indices.push_back(static_cast<int>(p));
    out.key_tokens.insert(out.key_tokens.end(), m.token_indices.begin(), m.token_indices.end());
    out.slots.push_back(std::move(m));
  }
  std::sort(out.key_tokens.begin(), out.key_tokens.end());
  out.key_tokens.erase(std::unique(out.key_tokens.begin(), out.key_tokens.end()),
                       out.key_tokens.end());
  if (out.key_tokens.empty()) {
    std::string list;
    for (const auto& [s, ph] : phrases) {
      std::string p;
      for (const auto& w : ph) p += (p.empty() ? "" : " ") + w;
      list += (list.empty() ? "" : ", ") + p;
    }
    return make_error(
        ErrorCode::kNotFound,
        "instruction names no object, task, position or orientation (searched: " + list + ")");
  }
  return out;
}

}  // namespace grasprt::diffusion
