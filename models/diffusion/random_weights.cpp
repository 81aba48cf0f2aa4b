#include "models/diffusion/random_weights.hpp"

#include <cmath>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>

#include "engine/rng.hpp"
#include "weights/writer.hpp"

namespace grasprt::diffusion {
namespace {

bool is_norm_gamma(const TensorSpec& s) {
  return s.shape.size() == 1 && s.name.find("norm") != std::string::npos && s.name.size() > 7 &&
         s.name.compare(s.name.size() - 7, 7, ".weight") == 0;
}

size_t numel(const TensorSpec& s) {
  size_t n = 1;
  for (int64_t d : s.shape) n *= static_cast<size_t>(d);
  return n;
}

}  // namespace

void fill_random_weight(const TensorSpec& s, uint64_t seed, uint64_t index, RandomInit init,
                        float* d) {
  const size_t n = numel(s);
  Philox(seed, index).fill_normal(d, n);
  const bool gamma = is_norm_gamma(s);
  float scale = 0.05f, shift = gamma ? 1.0f : 0.0f;
  if (init == RandomInit::kFanIn && !gamma) {
    if (s.shape.size() >= 2) {
      scale = static_cast<float>(1.0 / std::sqrt(static_cast<double>(n / s.shape[0])));
    } else {
      scale = 0.02f;
    }
  }
  for (size_t i = 0; i < n; ++i) d[i] = scale * d[i] + shift;
}

Result<weights::WeightsFile> random_weights_file(const std::vector<PrefixedSpecs>& models,
                                                 uint64_t seed) {
  weights::Writer w;
  std::vector<Tensor> keep;
  uint64_t stream = 0;
  for (const PrefixedSpecs& m : models) {
    for (const TensorSpec& s : m.specs) {
      GRASPRT_ASSIGN_OR_RETURN(Shape shape,
                               Shape::from(s.shape.data(), static_cast<int>(s.shape.size())));
      GRASPRT_ASSIGN_OR_RETURN(Tensor t, Tensor::empty(shape, DType::kF32));
      fill_random_weight(s, seed, stream++, RandomInit::kFixedScale, t.data<float>());
      GRASPRT_RETURN_IF_ERROR(w.add_tensor(m.prefix.empty() ? s.name : m.prefix + "." + s.name, t));
      keep.push_back(std::move(t));
    }
  }
  GRASPRT_ASSIGN_OR_RETURN(std::vector<std::byte> bytes, w.to_bytes());
  auto owner = std::make_shared<std::vector<std::byte>>(std::move(bytes));
  return weights::WeightsFile::from_memory(owner, owner->data(), owner->size(),
                                           weights::OpenOptions{}, "<seeded random weights>");
}

Status write_random_safetensors(const std::string& path, const PrefixedSpecs& model, uint64_t seed,
                                RandomInit init) {
  nlohmann::json header = nlohmann::json::object();
  size_t offset = 0, largest = 0;
  for (const TensorSpec& s : model.specs) {
    const size_t bytes = numel(s) * sizeof(float);
    const std::string name = model.prefix.empty() ? s.name : model.prefix + "." + s.name;
    header[name] = {
        {"dtype", "F32"}, {"shape", s.shape}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
    largest = std::max(largest, numel(s));
  }
  std::string h = header.dump();
  h.append((8 - h.size() % 8) % 8, ' ');
  const std::string tmp = path + ".tmp";
  std::unique_ptr<FILE, int (*)(FILE*)> f(std::fopen(tmp.c_str(), "wb"), &std::fclose);
  if (!f) return make_error(ErrorCode::kIo, "cannot write '" + tmp + "'");
  const uint64_t hn = h.size();
  std::vector<float> buf(largest);
  bool ok = std::fwrite(&hn, 8, 1, f.get()) == 1 &&
            std::fwrite(h.data(), 1, h.size(), f.get()) == h.size();
  // Data in spec order, as the offsets were assigned (the JSON header lists
  // names sorted, which safetensors allows: each entry carries its offsets).
  uint64_t index = 0;
  for (const TensorSpec& s : model.specs) {
    if (!ok) break;
    fill_random_weight(s, seed, index++, init, buf.data());
    ok = std::fwrite(buf.data(), sizeof(float), numel(s), f.get()) == numel(s);
  }
  ok = ok && std::fclose(f.release()) == 0;
  if (!ok || std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return make_error(ErrorCode::kIo, "cannot write '" + path + "'");
  }
  return Status::ok();
}

}  // namespace grasprt::diffusion
