#include <gtest/gtest.h>

#include <fstream>

#include "models/diffusion/instruction_parser.hpp"

namespace grasprt::diffusion {
namespace {

const std::string kData = std::string(GRASPRT_SOURCE_DIR) + "/tests/diffusion/data/";

std::vector<std::string> read_lines(const std::string& path) {
  std::ifstream f(path);
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(f, line)) lines.push_back(line);
  return lines;
}

class InstructionParser : public ::testing::Test {
 protected:
  void SetUp() override {
    auto t = make_bpe_tokenizer(read_lines(kData + "bpe_vocab.txt"),
                                read_lines(kData + "bpe_merges.txt"));
    ASSERT_TRUE(t.is_ok()) << t.status().to_string();
    tok_ = std::move(t).value();
  }
  ParsedInstruction parse(const std::string& prompt, PromptTokens* tokens_out = nullptr) {
    auto t = tok_->encode(prompt);
    EXPECT_TRUE(t.is_ok());
    auto r = parse_instruction(*t);
    EXPECT_TRUE(r.is_ok()) << r.status().to_string();
    if (tokens_out) *tokens_out = *t;
    return r.is_ok() ? *r : ParsedInstruction{};
  }
  static std::string slot_text(const ParsedInstruction& p, Slot s) {
    for (const auto& m : p.slots)
      if (m.slot == s) return m.text;
    return "<none>";
  }
  // The decoded tokens at the key indices, concatenated.
  std::string key_text(const PromptTokens& t, const ParsedInstruction& p) {
    std::string s;
    for (int i : p.key_tokens) s += tok_->token(t.ids[static_cast<size_t>(i)]) + "|";
    return s;
  }
  std::unique_ptr<TextTokenizer> tok_;
};

TEST_F(InstructionParser, AllFiveTemplates) {
  struct Want {
    std::string prompt;
    int id;
    std::string object, task, position, orientation;
    size_t missing = 0;
  };
  const std::vector<Want> cases = {
      {"Ensure that the mug is grasped from the handle in the upper-left to perform the pour "
       "water.",
       1, "mug", "pour water", "handle", "upper left"},
      {"To carry out the wrap-grasp, please grasp the bottle from the body at the specified right.",
       2, "bottle", "wrap grasp", "body", "right"},
      {"For the handing, ensure the bowl can be picked up from the wall within that front-left.", 3,
       "bowl", "handing", "wall", "front left"},
      {"To execute the stab, secure the knife by grasping it from the handle in the given "
       "lower-right.",
       4, "knife", "stab", "handle", "lower right"},
      {"Please grasp the mug to pour water, ensuring that it can be grasped from the handle "
       "upper-right.",
       5, "mug", "pour water", "handle", "upper right"},
      // Table II: position and orientation may swap in template 5.
      {"Please grasp the bottle to open, ensuring that it can be grasped from the upper opening.",
       5, "bottle", "open", "opening", "upper"},
      // Free text inside a slot (the paper's example): no orientation phrase at
      // either end of the shared span, so all of it is the position.
      {"Please grasp the mug to pour water, ensuring that it can be grasped from the position "
       "right above the handle.",
       5, "mug", "pour water", "position right above the handle", "<none>", 1},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.prompt);
    const auto p = parse(c.prompt);
    EXPECT_EQ(p.template_id, c.id);
    EXPECT_EQ(slot_text(p, Slot::kObject), c.object);
    EXPECT_EQ(slot_text(p, Slot::kTask), c.task);
    EXPECT_EQ(slot_text(p, Slot::kPosition), c.position);
    EXPECT_EQ(slot_text(p, Slot::kOrientation), c.orientation);
    EXPECT_EQ(p.missing.size(), c.missing);
  }
}

TEST_F(InstructionParser, KeyTokensPointAtTheSlotWordsTokens) {
  PromptTokens t;
  const auto p = parse(
      "Ensure that the MUG is grasped from the Handle in the upper-left to perform the grasp.", &t);
  ASSERT_EQ(p.template_id, 1);
  // Every key token belongs to a slot word; the "-" of upper-left is not a key token.
  EXPECT_EQ(key_text(t, p), "mug</w>|handle</w>|upper</w>|left</w>|grasp</w>|");
  for (int i : p.key_tokens) {
    EXPECT_GE(i, 1);
    EXPECT_LE(i, t.num_tokens - 2);
  }
  // Index check by hand: BOS=0, "ensure"(1) "that"(2) "the"(3) "mug"(4).
  EXPECT_EQ(p.key_tokens.front(), 4);
}

TEST_F(InstructionParser, FreeTextVocabularyLookUp) {
  PromptTokens t;
  const auto p = parse("grasp the knife near its handle from the lower-left for cutting", &t);
  EXPECT_EQ(p.template_id, 0);
  EXPECT_EQ(slot_text(p, Slot::kObject), "knife");
  EXPECT_EQ(slot_text(p, Slot::kTask), "cutting");  // the leading "grasp the" is the verb
  EXPECT_EQ(slot_text(p, Slot::kPosition), "handle");
  EXPECT_EQ(slot_text(p, Slot::kOrientation), "lower left");
  const auto q = parse("pick up the bowl");
  EXPECT_EQ(slot_text(q, Slot::kObject), "bowl");
  EXPECT_EQ(q.missing.size(), 3u);
}

TEST_F(InstructionParser, NoVocabularyWordIsAClearError) {
  auto t = tok_->encode("hello there, general kenobi");
  ASSERT_TRUE(t.is_ok());
  auto r = parse_instruction(*t);
  EXPECT_EQ(r.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(r.status().message().find("no object, task, position or orientation"),
            std::string::npos);
  EXPECT_NE(r.status().message().find("mug"), std::string::npos);
}

TEST_F(InstructionParser, HostilePromptStaysFast) {
  std::string prompt = "ensure that the mug is grasped from the";
  for (int i = 0; i < 3000; ++i) prompt += " the";
  const auto p = parse(prompt);  // falls back to free text within the match budget
  EXPECT_EQ(slot_text(p, Slot::kObject), "mug");
}

TEST_F(InstructionParser, RejectsInconsistentTokens) {
  auto t = tok_->encode("grasp the mug");
  ASSERT_TRUE(t.is_ok());
  PromptTokens bad = *t;
  bad.token_word[1] = 99;
  EXPECT_EQ(parse_instruction(bad).status().code(), ErrorCode::kInvalidArgument);
}

}  // namespace
}  // namespace grasprt::diffusion
