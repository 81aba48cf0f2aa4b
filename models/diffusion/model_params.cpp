#include "models/diffusion/model_params.hpp"

#include <nlohmann/json.hpp>
#include <type_traits>
#include <variant>

namespace grasprt::diffusion {

std::string ParamSource::full(const std::string& name) const {
  return prefix_.empty() ? name : prefix_ + "." + name;
}

ParamSource ParamSource::sub(const std::string& child) const {
  ParamSource s(file_, full(child));
  s.with_vjp_ = with_vjp_;
  s.root_len_ = root_len_;
  return s;
}

std::string ParamSource::module_name() const {
  if (prefix_.size() <= root_len_) return "";
  return prefix_.substr(root_len_ == 0 ? 0 : root_len_ + 1);
}

Result<Tensor> ParamSource::get(const std::string& name, const Shape& shape) const {
  const std::string n = full(name);
  if (file_ == nullptr)
    return make_error(ErrorCode::kInvalidArgument, "no weights file for '" + n + "'");
  auto t = file_->get(n);
  if (!t) {
    return make_error(t.status().code(), "weights tensor '" + n + "' (expected shape " +
                                             shape.to_string() + "): " + t.status().message());
  }
  if (!(t->shape() == shape)) {
    return make_error(ErrorCode::kShapeMismatch, "weights tensor '" + n + "' has shape " +
                                                     t->shape().to_string() + ", expected " +
                                                     shape.to_string());
  }
  if (t->dtype() == DType::kF32) return std::move(t).value();
  return t->to(DType::kF32);
}

void ParamSource::release(const Tensor& view) const {
  if (file_ == nullptr || !view.defined()) return;
  file_->release_resident_pages(
      std::span<const std::byte>(static_cast<const std::byte*>(view.raw()), view.nbytes()));
}

namespace {

nlohmann::json to_json(const weights::MetaValue& v) {
  return std::visit(
      [](const auto& x) -> nlohmann::json {
        using T = std::decay_t<decltype(x)>;
        if constexpr (std::is_same_v<T, std::string>) {
          // Values the embedder could not type (null, nested arrays, arrays of
          // objects) travel as their JSON text.
          if (x == "null" || (!x.empty() && (x.front() == '[' || x.front() == '{'))) {
            auto j = nlohmann::json::parse(x, nullptr, false);
            if (!j.is_discarded()) return j;
          }
          return x;
        } else if constexpr (std::is_same_v<T, std::vector<bool>>) {
          nlohmann::json a = nlohmann::json::array();
          for (bool b : x) a.push_back(b);
          return a;
        } else {
          return nlohmann::json(x);
        }
      },
      v.storage());
}

}  // namespace

Result<std::string> config_json_from_metadata(const weights::WeightsFile& file,
                                              const std::string& prefix) {
  const std::string head = prefix.empty() ? "config." : prefix + ".config.";
  nlohmann::json root = nlohmann::json::object();
  bool any = false;
  for (const auto& e : file.metadata().entries()) {
    if (e.key.rfind(head, 0) != 0) continue;
    any = true;
    nlohmann::json* node = &root;
    std::string rest = e.key.substr(head.size());
    size_t dot;
    while ((dot = rest.find('.')) != std::string::npos) {
      node = &(*node)[rest.substr(0, dot)];
      if (!node->is_object()) *node = nlohmann::json::object();
      rest = rest.substr(dot + 1);
    }
    (*node)[rest] = to_json(e.value);
  }
  if (!any) {
    return make_error(ErrorCode::kNotFound, file.source() + ": no model config under metadata '" +
                                                head + "*' (convert with --config " +
                                                (prefix.empty() ? "" : prefix + "=") +
                                                "config.json)");
  }
  return root.dump();
}

}  // namespace grasprt::diffusion
