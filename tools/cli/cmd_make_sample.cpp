// `grasprt make-sample -o FILE`: writes a small deterministic weights file
// (a toy linear layer, a conv kernel in bf16, an embedding table in f16, an
// index tensor, config and a tiny tokenizer vocabulary) to show the format
// end to end: `grasprt make-sample -o sample.grw && grasprt inspect sample.grw`.
// `--diffusion pixel|latent [--seed N]` writes instead a tiny GraspControl
// diffusion model with seeded random weights (models/diffusion/sample_model.hpp)
// for `grasprt grasp-sketch --weights`; `latent` carries a VAE.
#include <cstdio>
#include <string>
#include <vector>

#include "engine/rng.hpp"
#include "engine/tensor.hpp"
#include "models/diffusion/sample_model.hpp"
#include "tools/cli/args.hpp"
#include "tools/cli/cli_output_flag.hpp"
#include "tools/cli/command.hpp"
#include "weights/writer.hpp"

namespace grasprt::cli {
namespace {

Result<Tensor> random_f32(const Shape& shape, uint64_t seed, float scale) {
  GRASPRT_ASSIGN_OR_RETURN(Tensor t, Tensor::empty(shape, DType::kF32));
  Philox(seed).fill_normal(t.data<float>(), static_cast<size_t>(t.numel()));
  for (int64_t i = 0; i < t.numel(); ++i) t.data<float>()[i] *= scale;
  return t;
}

Status write_sample(const std::string& path) {
  weights::Writer w;
  w.set_metadata("general.name", std::string("grasprt sample weights"));
  w.set_metadata("sample.config.hidden_size", int64_t{16});
  w.set_metadata("sample.config.block_out_channels", std::vector<int64_t>{32, 64});
  w.set_metadata("sample.config.norm_eps", 1e-5);
  w.set_metadata("sample.config.use_bias", true);
  w.set_metadata("tokenizer.vocab", std::vector<std::string>{"<|startoftext|>", "<|endoftext|>",
                                                             "a</w>", "grasp</w>", "mug</w>"});
  w.set_metadata("tokenizer.merges", std::vector<std::string>{"g r", "gr a", "gra sp</w>"});
  GRASPRT_ASSIGN_OR_RETURN(Tensor lin_w, random_f32({16, 8}, 1, 0.1f));
  GRASPRT_ASSIGN_OR_RETURN(Tensor lin_b, random_f32({16}, 2, 0.01f));
  GRASPRT_ASSIGN_OR_RETURN(Tensor conv, random_f32({4, 3, 3, 3}, 3, 0.2f));
  GRASPRT_ASSIGN_OR_RETURN(Tensor emb, random_f32({5, 16}, 4, 1.0f));
  GRASPRT_ASSIGN_OR_RETURN(Tensor conv_bf16, conv.to(DType::kBF16));
  GRASPRT_ASSIGN_OR_RETURN(Tensor emb_f16, emb.to(DType::kF16));
  GRASPRT_ASSIGN_OR_RETURN(Tensor ids, Tensor::empty({5}, DType::kI64));
  for (int64_t i = 0; i < 5; ++i) ids.data<int64_t>()[i] = i;
  GRASPRT_RETURN_IF_ERROR(w.add_tensor("sample.linear.weight", lin_w));
  GRASPRT_RETURN_IF_ERROR(w.add_tensor("sample.linear.bias", lin_b));
  GRASPRT_RETURN_IF_ERROR(w.add_tensor("sample.conv.weight", conv_bf16));
  GRASPRT_RETURN_IF_ERROR(w.add_tensor("sample.token_embedding.weight", emb_f16));
  GRASPRT_RETURN_IF_ERROR(w.add_tensor("sample.position_ids", ids));
  return w.write(path);
}

}  // namespace

int cmd_make_sample(int argc, char** argv) {
  std::vector<char*> av = with_long_output_flag(argc, argv);
  auto args = Args::parse(argc, av.data(), {"output", "diffusion", "seed"}, {"help"});
  if (!args) return report_error("make-sample", args.status());
  if (args->has("help") || !args->has("output")) {
    std::fprintf(args->has("help") ? stdout : stderr,
                 "usage: grasprt make-sample -o FILE.grw [--diffusion pixel|latent [--seed N]]\n");
    return args->has("help") ? 0 : 2;
  }
  const std::string path = *args->get("output");
  if (auto kind = args->get("diffusion")) {
    if (*kind != "pixel" && *kind != "latent") {
      return report_error("make-sample",
                          make_error(ErrorCode::kInvalidArgument,
                                     "--diffusion must be pixel or latent, got '" + *kind + "'"));
    }
    auto seed = args->get_int("seed", 0);
    if (!seed) return report_error("make-sample", seed.status());
    const Status s =
        diffusion::write_sample_model(path,
                                      *kind == "latent" ? diffusion::SampleModelKind::kLatent
                                                        : diffusion::SampleModelKind::kPixel,
                                      static_cast<uint64_t>(seed.value()));
    if (!s) return report_error("make-sample", s);
    std::printf("wrote %s (%s diffusion model, seeded random weights)\n", path.c_str(),
                kind->c_str());
    return 0;
  }
  if (Status s = write_sample(path); !s) return report_error("make-sample", s);
  std::printf("wrote %s\n", path.c_str());
  return 0;
}

}  // namespace grasprt::cli
