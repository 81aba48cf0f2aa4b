// GraspControl instruction parsing (paper Sec. III, Tables I and II): finds
// the words that fill <object>, <task>, <position>, <orientation> and maps
// them to token indices of the text encoder's tokenization: the set S of the
// text attention loss.
//
// Matching runs on the tokenizer's normalized words (lower-case CLIP
// pre-tokens) with punctuation pieces ignored, so "Upper-Left," and
// "upper left" read the same.
//  1. Template: the five Table II templates, each slot taking one or more
//     words (free text allowed in a slot, as in the paper's example). In
//     template 5 "<position> <orientation>" share one span, split by the
//     orientation vocabulary at either end (the paper allows either order).
//  2. Free text: vocabulary look-up over the whole prompt, longest phrase
//     first; "grasp"/"grasped"/"grasping" followed by "the"/"it"/"a" is the
//     verb, not the task.
// S = every token of every slot word that holds a letter or digit, as
// indices into the 77-token context (BOS is index 0).
#pragma once

#include <string>
#include <vector>

#include "engine/status.hpp"
#include "models/diffusion/text_tokenizer.hpp"

namespace grasprt::diffusion {

enum class Slot { kObject = 0, kTask = 1, kPosition = 2, kOrientation = 3 };
const char* to_string(Slot s);

// Phrases per slot (any case; hyphens and spaces are equivalent).
struct InstructionVocabulary {
  std::vector<std::string> objects, tasks, positions, orientations;
  static InstructionVocabulary table_one();  // GraspControl Table I
};

struct SlotMatch {
  Slot slot = Slot::kObject;
  std::string text;                // the filler's words joined by spaces
  std::vector<int> word_indices;   // into PromptTokens::words
  std::vector<int> token_indices;  // into PromptTokens::ids
};

struct ParsedInstruction {
  int template_id = 0;           // 1..5 (Table II row), 0 = free-text look-up
  std::vector<SlotMatch> slots;  // in slot order; slots not found are absent
  std::vector<int> key_tokens;   // S: sorted, unique, each in [1, num_tokens - 2]
  std::vector<Slot> missing;     // slots the prompt did not fill
};

// Errors: kNotFound when no slot word is found at all (the message lists
// the vocabulary that was searched); kInvalidArgument if `tokens` is
// inconsistent (token_word outside words).
Result<ParsedInstruction> parse_instruction(
    const PromptTokens& tokens,
    const InstructionVocabulary& vocab = InstructionVocabulary::table_one());

// The Table II templates with <object>, <task>, <position>, <orientation>.
const std::vector<std::string>& instruction_templates();

}  // namespace grasprt::diffusion
