#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "models/diffusion/clip_pretokenizer.hpp"
#include "models/diffusion/text_tokenizer.hpp"
#include "models/diffusion/tokenizer_metadata.hpp"
#include "tests/diffusion/diffusion_test_util.hpp"

namespace grasprt::diffusion {
namespace {

const std::string kData = std::string(GRASPRT_SOURCE_DIR) + "/tests/diffusion/data/";

std::vector<std::string> read_lines(const std::string& path) {
  std::ifstream f(path);
  EXPECT_TRUE(f.good()) << path;
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(f, line)) lines.push_back(line);
  return lines;
}

std::string long_prompt() {
  std::string s;
  for (int i = 0; i < 30; ++i) s += "grasp the mug from the handle, ";
  return s;
}

std::vector<std::string> prompts() {
  return {
      "Please grasp the mug to pour water, ensuring that it can be grasped from the handle "
      "upper-left.",
      "Ensure that the Bottle is grasped from the OPENING in the right to perform the open.",
      "To execute the stab, secure the knife by grasping it from the handle in the given "
      "lower-right!!!",
      "xylophone quizzically zebra-like: juxtaposed?",  // words the corpus never saw
      "it's the robot's cup; don't drop it... we'll see, they'd say, I'm sure, you've been, "
      "they're here",
      "Tabs\tand\nnew lines\r\n  and   many    spaces",
      "numbers 12345 and 3.14159 and 2nd place, 1/2 cup",
      "caf\xC3\xA9 na\xC3\xAFve \xC2\xBD \xE4\xB8\xAD\xE6\x96\x87 \xF0\x9F\x98\x80 \xC3\x9F "
      "\xC4\xB0stanbul",  // é ï ½ 中文 😀 ß İ
      "control\x01chars\x7f and zero\xE2\x80\x8Bwidth",
      "<|startoftext|> literal <|endoftext|> tokens",
      "(brackets) [square] {curly} \"quotes\" 'single' #hash @at $dollar %percent &amp; *star",
      long_prompt(),
      "a",
  };
}

void compare(const std::string& kind, const TextTokenizer& tok) {
  const std::string dir = grasprt::testing::temp_dir();
  const auto ps = prompts();
  std::ofstream(dir + "/prompts.json") << nlohmann::json(ps).dump();
  const std::string vocab = kData + (kind == "bpe" ? "bpe_vocab.txt" : "word_vocab.txt");
  std::string out;
  const int rc = grasprt::testing::run_python(
      "tests/diffusion/clip_tokenizer_reference.py",
      {kind, vocab, kData + "bpe_merges.txt", dir + "/prompts.json", dir + "/out.json"}, &out);
  ASSERT_EQ(rc, 0) << out;
  std::ifstream f(dir + "/out.json");
  const auto ref = nlohmann::json::parse(f);
  ASSERT_EQ(ref.size(), ps.size());
  for (size_t i = 0; i < ps.size(); ++i) {
    SCOPED_TRACE("prompt " + std::to_string(i) + ": " + ps[i].substr(0, 60));
    auto r = tok.encode(ps[i]);
    ASSERT_TRUE(r.is_ok()) << r.status().to_string();
    const auto want = ref[i]["ids"].get<std::vector<int32_t>>();
    EXPECT_EQ(r->ids, want);
    EXPECT_EQ(r->num_tokens, ref[i]["num_tokens"].get<int>());
    EXPECT_EQ(r->truncated, ref[i]["truncated"].get<bool>());
    if (kind == "word") {
      EXPECT_EQ(r->unknown_words, ref[i]["unknown"].get<std::vector<std::string>>());
    }
    ASSERT_EQ(r->ids.size(), 77u);
    ASSERT_EQ(r->token_word.size(), 77u);
  }
}

std::unique_ptr<TextTokenizer> bpe() {
  auto t =
      make_bpe_tokenizer(read_lines(kData + "bpe_vocab.txt"), read_lines(kData + "bpe_merges.txt"));
  EXPECT_TRUE(t.is_ok()) << t.status().to_string();
  return t.is_ok() ? std::move(t).value() : nullptr;
}

std::unique_ptr<TextTokenizer> words() {
  auto t = make_word_tokenizer(read_lines(kData + "word_vocab.txt"), SpecialTokens{});
  EXPECT_TRUE(t.is_ok()) << t.status().to_string();
  return t.is_ok() ? std::move(t).value() : nullptr;
}

TEST(Tokenizer, BpeMatchesReferenceTokenizer) {
  auto t = bpe();
  ASSERT_NE(t, nullptr);
  EXPECT_GT(t->vocab_size(), 2000);
  compare("bpe", *t);
}

TEST(Tokenizer, WordLevelMatchesReferenceAndReportsUnknownWords) {
  auto t = words();
  ASSERT_NE(t, nullptr);
  compare("word", *t);
  auto r = t->encode("grasp the xylophone");
  ASSERT_TRUE(r.is_ok());
  EXPECT_EQ(r->unknown_words, std::vector<std::string>{"xylophone"});
  EXPECT_EQ(r->ids[3], 1);  // unk = <|endoftext|> = id 1 in the word fixture
}

TEST(Tokenizer, BpeNeverFailsOnUnknownWordsAndFramesTheIds) {
  auto t = bpe();
  ASSERT_NE(t, nullptr);
  auto r = t->encode("qqqzzxj mug");
  ASSERT_TRUE(r.is_ok());
  const int bos = r->ids[0];
  EXPECT_EQ(t->token(bos), "<|startoftext|>");
  EXPECT_GT(r->num_tokens, 4);  // unknown word decomposed into several byte-level pieces
  EXPECT_EQ(t->token(r->ids[static_cast<size_t>(r->num_tokens - 1)]), "<|endoftext|>");
  for (size_t i = static_cast<size_t>(r->num_tokens); i < 77; ++i)
    EXPECT_EQ(t->token(r->ids[i]), "<|endoftext|>");
  EXPECT_TRUE(r->unknown_words.empty());
  EXPECT_EQ(t->token(r->ids[static_cast<size_t>(r->num_tokens - 2)]), "mug</w>");
  EXPECT_EQ(r->words, (std::vector<std::string>{"qqqzzxj", "mug"}));
  EXPECT_EQ(r->token_word[1], 0);
  EXPECT_EQ(r->token_word[static_cast<size_t>(r->num_tokens - 2)], 1);
  EXPECT_EQ(r->token_word[0], -1);
}

TEST(Tokenizer, TruncatesLongPromptsKeepingEosWithWarning) {
  auto t = bpe();
  ASSERT_NE(t, nullptr);
  auto r = t->encode(long_prompt());
  ASSERT_TRUE(r.is_ok());
  EXPECT_TRUE(r->truncated);
  EXPECT_EQ(r->num_tokens, 77);
  EXPECT_EQ(t->token(r->ids[76]), "<|endoftext|>");
  EXPECT_NE(r->warning.find("truncated to 77"), std::string::npos) << r->warning;
  auto s = t->encode("grasp the mug");
  ASSERT_TRUE(s.is_ok());
  EXPECT_FALSE(s->truncated);
  EXPECT_TRUE(s->warning.empty());
}

TEST(Tokenizer, HostilePromptsCostLinearTime) {
  auto t = bpe();
  ASSERT_NE(t, nullptr);
  const std::string giant_word(2'000'000, 'q');
  std::string many_words;
  for (int i = 0; i < 200'000; ++i) many_words += "zq ";
  for (const std::string* p : std::vector<const std::string*>{&giant_word, &many_words}) {
    auto r = t->encode(*p);
    ASSERT_TRUE(r.is_ok());
    EXPECT_TRUE(r->truncated);
    EXPECT_EQ(r->num_tokens, 77);
    EXPECT_LT(r->warning.size(), 400u);
  }
}

TEST(Tokenizer, EmptyPromptErrorsButUnconditionalEncodes) {
  auto t = bpe();
  ASSERT_NE(t, nullptr);
  for (const char* p : {"", "   ", "\t\n", "\x01\x02"}) {
    auto r = t->encode(p);
    EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument) << "'" << p << "'";
    EXPECT_NE(r.status().message().find("empty prompt"), std::string::npos);
  }
  const PromptTokens u = t->encode_unconditional();
  EXPECT_EQ(u.num_tokens, 2);
  EXPECT_EQ(t->token(u.ids[0]), "<|startoftext|>");
  EXPECT_EQ(t->token(u.ids[1]), "<|endoftext|>");
}

TEST(Tokenizer, InvalidUtf8IsDroppedNotFatal) {
  auto t = bpe();
  ASSERT_NE(t, nullptr);
  auto a = t->encode("grasp \xff\xfe the \xC3 mug \xE2\x82");
  auto b = t->encode("grasp  the  mug ");
  ASSERT_TRUE(a.is_ok());
  ASSERT_TRUE(b.is_ok());
  EXPECT_EQ(a->ids, b->ids);
}

TEST(Tokenizer, RejectsBrokenVocabularies) {
  auto vocab = read_lines(kData + "bpe_vocab.txt");
  auto merges = read_lines(kData + "bpe_merges.txt");
  auto dup = vocab;
  dup.push_back(dup[5]);
  auto r = make_bpe_tokenizer(dup, merges);
  EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("duplicate"), std::string::npos);
  auto no_eos = vocab;
  no_eos.pop_back();
  r = make_bpe_tokenizer(no_eos, merges);
  EXPECT_EQ(r.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(r.status().message().find("<|endoftext|>"), std::string::npos);
  auto bad = merges;
  bad.push_back("abc");
  r = make_bpe_tokenizer(vocab, bad);
  EXPECT_EQ(r.status().code(), ErrorCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("'abc'"), std::string::npos);
}

TEST(Pretokenizer, ClipPatternPieces) {
  const std::string n = normalize_prompt("Hello, World! It's  UPPER-left... can't!'s");
  EXPECT_EQ(n, "hello, world! it's upper-left... can't!'s");
  std::vector<std::string> got;
  for (const auto& p : pretokenize(n)) got.push_back(p.text);
  EXPECT_EQ(got, (std::vector<std::string>{"hello", ",", "world", "!", "it", "'s", "upper", "-",
                                           "left", "...", "can", "'t", "!'", "s"}));
}

}  // namespace
}  // namespace grasprt::diffusion

namespace grasprt::diffusion {
namespace {

TEST(TokenizerMetadata, RoundTripAndNamedErrors) {
  const auto vocab = read_lines(kData + "bpe_vocab.txt");
  const auto merges = read_lines(kData + "bpe_merges.txt");
  auto direct = make_bpe_tokenizer(vocab, merges);
  ASSERT_TRUE(direct.is_ok());
  auto meta = tokenizer_metadata(TokenizerKind::kClipBpe, vocab, merges, SpecialTokens{});
  auto t = tokenizer_from_metadata(meta);
  ASSERT_TRUE(t.is_ok()) << t.status().to_string();
  const std::string p =
      "Please grasp the bottle to open, ensuring that it can be grasped from the opening upper.";
  EXPECT_EQ((*t)->encode(p)->ids, (*direct)->encode(p)->ids);
  auto words = tokenizer_from_metadata(tokenizer_metadata(
      TokenizerKind::kWordLevel, read_lines(kData + "word_vocab.txt"), {}, SpecialTokens{}));
  ASSERT_TRUE(words.is_ok()) << words.status().to_string();
  auto missing = meta;
  missing.erase("tokenizer.merges");
  auto r = tokenizer_from_metadata(missing);
  EXPECT_EQ(r.status().code(), ErrorCode::kNotFound);
  EXPECT_NE(r.status().message().find("tokenizer.merges"), std::string::npos);
  auto bad = meta;
  bad["tokenizer.vocab"] = "{\"a\": 1}";
  EXPECT_EQ(tokenizer_from_metadata(bad).status().code(), ErrorCode::kInvalidArgument);
  bad = meta;
  bad["tokenizer.model_max_length"] = "77x";
  EXPECT_EQ(tokenizer_from_metadata(bad).status().code(), ErrorCode::kInvalidArgument);
  bad = meta;
  bad["tokenizer.kind"] = "sentencepiece";
  EXPECT_NE(tokenizer_from_metadata(bad).status().message().find("sentencepiece"),
            std::string::npos);
}

TEST(TokenizerMetadata, HuggingFaceFiles) {
  auto v = vocab_from_hf_json(R"({"b": 1, "a": 0, "c</w>": 2})");
  ASSERT_TRUE(v.is_ok());
  EXPECT_EQ(*v, (std::vector<std::string>{"a", "b", "c</w>"}));
  EXPECT_EQ(vocab_from_hf_json(R"({"a": 0, "b": 0})").status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(vocab_from_hf_json(R"({"a": 5})").status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(vocab_from_hf_json("[]").status().code(), ErrorCode::kInvalidArgument);
  EXPECT_EQ(merges_from_text("#version: 0.2\r\nh e\r\n\nhe llo</w>\n"),
            (std::vector<std::string>{"h e", "he llo</w>"}));
}

}  // namespace
}  // namespace grasprt::diffusion
