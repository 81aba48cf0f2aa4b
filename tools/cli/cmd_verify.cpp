// `grasprt verify FILE`: checks the header and every tensor CRC32C. Exit 0 when
// all match; 1 with each failing tensor named otherwise (2 for usage errors).
#include <chrono>
#include <cstdio>

#include "tools/cli/args.hpp"
#include "tools/cli/command.hpp"
#include "weights/reader.hpp"

namespace grasprt::cli {

int cmd_verify(int argc, char** argv) {
  auto args = Args::parse(argc, argv, {}, {"help"});
  if (!args) return report_error("verify", args.status());
  if (args->has("help") || args->positional().size() != 1) {
    std::fprintf(args->has("help") ? stdout : stderr, "usage: grasprt verify FILE.grw\n");
    return args->has("help") ? 0 : 2;
  }
  const std::string& path = args->positional()[0];
  const auto t0 = std::chrono::steady_clock::now();
  auto f = weights::WeightsFile::open(path, {weights::Verify::kOff});
  if (!f) return report_error("verify", f.status());
  size_t bad = 0;
  uint64_t bytes = 0;
  for (size_t i = 0; i < f->tensors().size(); ++i) {
    bytes += f->tensors()[i].byte_length;
    if (Status s = f->verify_tensor(i); !s) {
      std::fprintf(stderr, "grasprt verify: %s\n", s.to_string().c_str());
      ++bad;
    }
  }
  const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (bad > 0) {
    std::fprintf(stderr, "grasprt verify: %s: %zu of %zu tensors FAILED\n", path.c_str(), bad,
                 f->tensors().size());
    return 1;
  }
  std::printf("%s: ok (header and %zu tensors, %llu bytes, %.1f ms)\n", path.c_str(),
              f->tensors().size(), static_cast<unsigned long long>(bytes), sec * 1e3);
  return 0;
}

}  // namespace grasprt::cli
