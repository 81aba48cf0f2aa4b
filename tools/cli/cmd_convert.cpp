// `grasprt convert [PREFIX=]IN.safetensors ... -o OUT.grw [--config [PREFIX=]cfg.json[,...]]
//                  [--dtype f32|f16|bf16] [--map NAME[:KEY=N...][,NAME...]]`
//                  (docs/weights-format.md §10).
#include <chrono>
#include <cstdio>
#include <string>
#include <vector>

#include "tools/cli/args.hpp"
#include "tools/cli/cli_output_flag.hpp"
#include "tools/cli/command.hpp"
#include "weights/converter.hpp"
#include "weights/name_maps/name_map.hpp"

namespace grasprt::cli {
namespace {

constexpr const char* kUsage =
    "usage: grasprt convert [PREFIX=]IN.safetensors [[PREFIX=]IN2.safetensors ...] -o OUT.grw\n"
    "         [--config [PREFIX=]config.json[,[PREFIX=]config2.json]] [--dtype f32|f16|bf16]\n"
    "         [--map NAME[:KEY=N...][,NAME...]]   (grasprt convert --list-maps)\n"
    "Merges safetensors files into one .grw. PREFIX=FILE prefixes that file's tensor names\n"
    "with 'PREFIX.'; a config becomes typed metadata '[PREFIX.]config.*'.\n";

// "unet=path" -> {"unet", "path"}; a path without a valid prefix is kept whole.
weights::ConvertSource split_prefix(const std::string& arg) {
  const size_t eq = arg.find('=');
  if (eq != std::string::npos && eq > 0) {
    const std::string p = arg.substr(0, eq);
    bool ok = true;
    for (char c : p)
      ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.');
    if (ok) return {p, arg.substr(eq + 1)};
  }
  return {"", arg};
}

std::vector<std::string> split_commas(const std::string& s) {
  std::vector<std::string> out;
  size_t start = 0;
  while (start <= s.size()) {
    const size_t c = s.find(',', start);
    const std::string part =
        s.substr(start, c == std::string::npos ? std::string::npos : c - start);
    if (!part.empty()) out.push_back(part);
    if (c == std::string::npos) break;
    start = c + 1;
  }
  return out;
}

}  // namespace

int cmd_convert(int argc, char** argv) {
  std::vector<char*> av = with_long_output_flag(argc, argv);
  auto args =
      Args::parse(argc, av.data(), {"output", "config", "dtype", "map"}, {"list-maps", "help"});
  if (!args) return report_error("convert", args.status());
  if (args->has("help")) {
    std::printf("%s", kUsage);
    return 0;
  }
  if (args->has("list-maps")) {
    for (const auto& m : weights::name_maps()) {
      std::printf("%-32s %s\n", m.name, m.summary);
      for (const auto& p : m.params) {
        std::printf("%-32s   :%s=N  %s (default %lld)\n", "", p.name, p.meaning, p.default_value);
      }
    }
    return 0;
  }
  weights::ConvertOptions opt;
  for (const auto& p : args->positional()) opt.inputs.push_back(split_prefix(p));
  for (const auto& c : split_commas(args->get_or("config", "")))
    opt.configs.push_back(split_prefix(c));
  opt.maps = split_commas(args->get_or("map", ""));
  opt.output = args->get_or("output", "");
  if (auto d = args->get("dtype")) {
    opt.dtype = weights::file_dtype_from_name(*d);
    if (!opt.dtype) {
      return report_error("convert", make_error(ErrorCode::kInvalidArgument,
                                                "--dtype '" + *d + "' is not f32, f16 or bf16"));
    }
  }
  if (opt.inputs.empty() || opt.output.empty()) {
    std::fprintf(stderr, "%s", kUsage);
    return 2;
  }
  const auto t0 = std::chrono::steady_clock::now();
  auto sum = weights::convert_safetensors(opt);
  if (!sum) return report_error("convert", sum.status());
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "wrote %s: %zu tensors (%zu renamed, %zu dtype-converted), %llu source tensor bytes, "
      "%zu metadata entries, %.2f s\n",
      opt.output.c_str(), sum->tensors, sum->renamed, sum->converted,
      static_cast<unsigned long long>(sum->tensor_bytes), sum->metadata, s);
  return 0;
}

}  // namespace grasprt::cli
