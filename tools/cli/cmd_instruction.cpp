// `grasprt instruction`: tokenizes a grasp instruction and prints the slot
// words and the key-token indices S of the text attention loss.
#include <cstdio>
#include <fstream>

#include "models/diffusion/instruction_parser.hpp"
#include "models/diffusion/text_tokenizer.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"

namespace grasprt::cli {
namespace {

constexpr const char* kHelp =
    "usage: grasprt instruction \"PROMPT\" --vocab VOCAB.txt [--merges MERGES.txt]\n"
    "  --vocab FILE    one token per line, in id order\n"
    "  --merges FILE   merges.txt (CLIP byte-level BPE); without it the vocabulary is word level\n"
    "Prints the 77 token ids, the matched template and slots, and S.\n";

Result<std::vector<std::string>> read_lines(const std::string& path) {
  std::ifstream f(path);
  if (!f) return make_error(ErrorCode::kIo, "cannot read '" + path + "'");
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(f, line)) lines.push_back(line);
  return lines;
}

Status run(const Args& a) {
  if (a.positional().size() != 1) return make_error(ErrorCode::kInvalidArgument, "give one PROMPT");
  const auto vocab_path = a.get("vocab");
  if (!vocab_path) return make_error(ErrorCode::kInvalidArgument, "--vocab is required");
  GRASPRT_ASSIGN_OR_RETURN(const auto vocab, read_lines(*vocab_path));
  std::unique_ptr<diffusion::TextTokenizer> tok;
  if (auto merges_path = a.get("merges")) {
    GRASPRT_ASSIGN_OR_RETURN(const auto merges, read_lines(*merges_path));
    GRASPRT_ASSIGN_OR_RETURN(tok, diffusion::make_bpe_tokenizer(vocab, merges));
  } else {
    GRASPRT_ASSIGN_OR_RETURN(tok, diffusion::make_word_tokenizer(vocab, {}));
  }
  GRASPRT_ASSIGN_OR_RETURN(const diffusion::PromptTokens t, tok->encode(a.positional()[0]));
  if (t.truncated) std::fprintf(stderr, "warning: %s\n", t.warning.c_str());
  for (const auto& w : t.unknown_words)
    std::fprintf(stderr, "warning: unknown word '%s'\n", w.c_str());
  GRASPRT_ASSIGN_OR_RETURN(const diffusion::ParsedInstruction p, diffusion::parse_instruction(t));
  std::printf("ids:");
  for (int32_t id : t.ids) std::printf(" %d", id);
  std::printf("\ntokens: %d\ntemplate: %d\n", t.num_tokens, p.template_id);
  for (const auto& s : p.slots) {
    std::printf("%s: \"%s\" tokens", diffusion::to_string(s.slot), s.text.c_str());
    for (int i : s.token_indices) std::printf(" %d", i);
    std::printf("\n");
  }
  for (auto s : p.missing) std::printf("%s: (not found)\n", diffusion::to_string(s));
  std::printf("key tokens:");
  for (int i : p.key_tokens) std::printf(" %d", i);
  std::printf("\n");
  return Status::ok();
}

}  // namespace

int cmd_instruction(int argc, char** argv) {
  auto a = Args::parse(argc, argv, {"vocab", "merges"}, {"help"});
  if (!a.is_ok()) return report_error("instruction", a.status());
  if (a->has("help")) {
    std::printf("%s", kHelp);
    return 0;
  }
  const Status st = run(*a);
  return st.is_ok() ? 0 : report_error("instruction", st);
}

}  // namespace grasprt::cli
