#include "models/diffusion/random_weights.hpp"

#include <memory>

#include "engine/rng.hpp"
#include "weights/writer.hpp"

namespace grasprt::diffusion {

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
      float* d = t.data<float>();
      const auto n = static_cast<size_t>(t.numel());
      Philox(seed, stream++).fill_normal(d, n);
      const bool gamma = shape.rank() == 1 && s.name.find("norm") != std::string::npos &&
                         s.name.size() > 7 && s.name.compare(s.name.size() - 7, 7, ".weight") == 0;
      for (size_t i = 0; i < n; ++i) d[i] = 0.05f * d[i] + (gamma ? 1.0f : 0.0f);
      GRASPRT_RETURN_IF_ERROR(w.add_tensor(m.prefix.empty() ? s.name : m.prefix + "." + s.name, t));
      keep.push_back(std::move(t));
    }
  }
  GRASPRT_ASSIGN_OR_RETURN(std::vector<std::byte> bytes, w.to_bytes());
  auto owner = std::make_shared<std::vector<std::byte>>(std::move(bytes));
  return weights::WeightsFile::from_memory(owner, owner->data(), owner->size(),
                                           weights::OpenOptions{}, "<seeded random weights>");
}

}  // namespace grasprt::diffusion
