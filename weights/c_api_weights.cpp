// The weights part of the C API (engine/grasprt.h): a handle owns one
// WeightsFile; views point into its mapping.
#include <cstring>
#include <string>

#include "engine/c_api_support.hpp"
#include "weights/reader.hpp"

struct grasprt_weights {
  grasprt::weights::WeightsFile file;
};

namespace grasprt {
namespace {

using weights::TensorInfo;
using weights::WeightsFile;

Status null_argument(const char* what) {
  return make_error(ErrorCode::kInvalidArgument, std::string(what) + " is NULL");
}

Result<weights::Verify> to_verify(int v) {
  switch (v) {
    case GRASPRT_VERIFY_OFF:
      return weights::Verify::kOff;
    case GRASPRT_VERIFY_LAZY:
      return weights::Verify::kLazy;
    case GRASPRT_VERIFY_ON_LOAD:
      return weights::Verify::kOnLoad;
  }
  return make_error(ErrorCode::kInvalidArgument, "unknown verify mode " + std::to_string(v));
}

// Fills `out` for tensor `info`; lazily verifies it through bytes().
Status fill_view(const WeightsFile& f, const TensorInfo& info, grasprt_tensor_view* out) {
  GRASPRT_ASSIGN_OR_RETURN(std::span<const std::byte> bytes, f.bytes(info.name));
  *out = grasprt_tensor_view{};
  out->name = info.name.c_str();
  out->dtype = static_cast<uint32_t>(info.dtype);
  out->rank = static_cast<uint32_t>(info.shape.rank());
  for (int d = 0; d < info.shape.rank(); ++d) out->dims[d] = info.shape[d];
  out->data = bytes.empty() ? nullptr : bytes.data();
  out->byte_length = bytes.size();
  return Status::ok();
}

Status metadata_error(const WeightsFile& f, Status s) {
  s.with_context("'" + f.source() + "': ");
  return s;
}

}  // namespace
}  // namespace grasprt

extern "C" {

grasprt_status grasprt_weights_open(const char* path, int verify, grasprt_weights** out,
                                    grasprt_error* err) {
  using namespace grasprt;
  if (out != nullptr) *out = nullptr;
  return c_api_call(err, [&]() -> Status {
    if (path == nullptr) return null_argument("path");
    if (out == nullptr) return null_argument("out");
    GRASPRT_ASSIGN_OR_RETURN(weights::Verify mode, to_verify(verify));
    GRASPRT_ASSIGN_OR_RETURN(weights::WeightsFile file, weights::WeightsFile::open(path, {mode}));
    *out = new grasprt_weights{std::move(file)};
    return Status::ok();
  });
}

void grasprt_weights_close(grasprt_weights* weights) {
  delete weights;
}

size_t grasprt_weights_tensor_count(const grasprt_weights* weights) {
  return weights == nullptr ? 0 : weights->file.tensors().size();
}

grasprt_status grasprt_weights_find(const grasprt_weights* weights, const char* name,
                                    grasprt_tensor_view* out, grasprt_error* err) {
  using namespace grasprt;
  return c_api_call(err, [&]() -> Status {
    if (weights == nullptr) return null_argument("weights");
    if (name == nullptr) return null_argument("name");
    if (out == nullptr) return null_argument("out");
    const weights::TensorInfo* info = weights->file.find(name);
    if (info == nullptr) {
      return make_error(ErrorCode::kNotFound,
                        "'" + weights->file.source() + "': no tensor '" + std::string(name) + "'");
    }
    return fill_view(weights->file, *info, out);
  });
}

grasprt_status grasprt_weights_tensor_at(const grasprt_weights* weights, size_t index,
                                         grasprt_tensor_view* out, grasprt_error* err) {
  using namespace grasprt;
  return c_api_call(err, [&]() -> Status {
    if (weights == nullptr) return null_argument("weights");
    if (out == nullptr) return null_argument("out");
    const auto& all = weights->file.tensors();
    if (index >= all.size()) {
      return make_error(ErrorCode::kOutOfRange, "'" + weights->file.source() + "': tensor index " +
                                                    std::to_string(index) + " >= count " +
                                                    std::to_string(all.size()));
    }
    return fill_view(weights->file, all[index], out);
  });
}

grasprt_status grasprt_weights_verify_all(const grasprt_weights* weights, grasprt_error* err) {
  using namespace grasprt;
  return c_api_call(err, [&]() -> Status {
    if (weights == nullptr) return null_argument("weights");
    return weights->file.verify_all();
  });
}

grasprt_status grasprt_weights_metadata_int(const grasprt_weights* weights, const char* key,
                                            int64_t* out, grasprt_error* err) {
  using namespace grasprt;
  return c_api_call(err, [&]() -> Status {
    if (weights == nullptr) return null_argument("weights");
    if (key == nullptr) return null_argument("key");
    if (out == nullptr) return null_argument("out");
    auto v = weights->file.metadata().get_int(key);
    if (!v) return metadata_error(weights->file, v.status());
    *out = *v;
    return Status::ok();
  });
}

grasprt_status grasprt_weights_metadata_float(const grasprt_weights* weights, const char* key,
                                              double* out, grasprt_error* err) {
  using namespace grasprt;
  return c_api_call(err, [&]() -> Status {
    if (weights == nullptr) return null_argument("weights");
    if (key == nullptr) return null_argument("key");
    if (out == nullptr) return null_argument("out");
    auto v = weights->file.metadata().get_number(key);
    if (!v) return metadata_error(weights->file, v.status());
    *out = *v;
    return Status::ok();
  });
}

grasprt_status grasprt_weights_metadata_string(const grasprt_weights* weights, const char* key,
                                               const char** out, size_t* length,
                                               grasprt_error* err) {
  using namespace grasprt;
  return c_api_call(err, [&]() -> Status {
    if (weights == nullptr) return null_argument("weights");
    if (key == nullptr) return null_argument("key");
    if (out == nullptr) return null_argument("out");
    const weights::MetaValue* v = weights->file.metadata().find(key);
    const std::string* s = v == nullptr ? nullptr : v->get_if<std::string>();
    if (s == nullptr) {
      // Reuse the exact-type accessor's messages (not found / stored type).
      return metadata_error(weights->file, weights->file.metadata().get<std::string>(key).status());
    }
    *out = s->c_str();
    if (length != nullptr) *length = s->size();
    return Status::ok();
  });
}

}  // extern "C"
