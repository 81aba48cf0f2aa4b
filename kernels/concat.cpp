#include "kernels/concat.hpp"

#include <algorithm>
#include <cstring>
#include <string>

#include "engine/threads.hpp"
#include "kernels/tensor_args.hpp"

namespace grasprt::kernels {
namespace {

// Checks that every part matches `whole` except on axis 1, whose sizes sum up.
template <typename Part>
Status check_parts(const char* op, std::span<Part> parts, const Tensor& whole,
                   const char* whole_name, bool ref) {
  if (parts.empty())
    return make_error(ErrorCode::kInvalidArgument, std::string(op) + ": no inputs");
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(whole, op, whole_name, ref));
  if (whole.rank() < 2)
    return make_error(ErrorCode::kShapeMismatch, std::string(op) + ": " + whole_name +
                                                     " has shape " + whole.shape().to_string() +
                                                     ", need rank >= 2");
  int64_t channels = 0;
  for (size_t i = 0; i < parts.size(); ++i) {
    const Tensor& t = parts[i];
    const std::string name = "input " + std::to_string(i);
    GRASPRT_RETURN_IF_ERROR(check_float_tensor(t, op, name.c_str(), ref));
    GRASPRT_RETURN_IF_ERROR(check_same_dtype(t, whole, op, name.c_str(), whole_name));
    bool ok = t.rank() == whole.rank();
    for (int d = 0; ok && d < t.rank(); ++d) ok = d == 1 || t.dim(d) == whole.dim(d);
    if (!ok)
      return make_error(ErrorCode::kShapeMismatch,
                        std::string(op) + ": " + name + " has shape " + t.shape().to_string() +
                            ", incompatible with " + whole_name + " " + whole.shape().to_string() +
                            " outside axis 1");
    channels += t.dim(1);
  }
  if (channels != whole.dim(1))
    return make_error(ErrorCode::kShapeMismatch, std::string(op) + ": inputs have " +
                                                     std::to_string(channels) +
                                                     " channels in total but " + whole_name +
                                                     " has " + std::to_string(whole.dim(1)));
  return Status::ok();
}

int64_t inner_of(const Tensor& t) {
  int64_t s = 1;
  for (int d = 2; d < t.rank(); ++d) s *= t.dim(d);
  return s;
}

// Threads split the flat element range of the concatenated tensor (not the
// batch, which is 1 in the models): each copies the pieces of the
// (batch, part) segments that fall into its range, so a single large part
// still uses every thread. Chunks are at least kGrain elements.
constexpr int64_t kGrain = 1 << 16;

// Calls copy(part index, offset in part, offset in whole, count) for the
// segments overlapping whole-tensor elements [e0, e1).
template <typename Parts, typename Copy>
void for_segments(const Parts& parts, int64_t yc, int64_t inner, int64_t e0, int64_t e1,
                  Copy&& copy) {
  if (e0 >= e1) return;  // also keeps batch = 0 (no channels) out of the division
  const int64_t batch = yc * inner;
  int64_t b = e0 / batch;
  while (e0 < e1) {
    int64_t seg0 = b * batch;  // start of the current segment in the whole tensor
    for (size_t i = 0; i < parts.size() && e0 < e1; ++i) {
      const int64_t cnt = parts[i].dim(1) * inner;
      const int64_t s0 = std::max(e0, seg0), s1 = std::min(e1, seg0 + cnt);
      if (s0 < s1) {
        copy(i, b * cnt + (s0 - seg0), s0, s1 - s0);
        e0 = s1;
      }
      seg0 += cnt;
    }
    ++b;
  }
}

// Forward: y's block (n, part i) <- part i's block n. Backward: the reverse.
template <typename T>
void gather(std::span<const Tensor> parts, T* y, int64_t n, int64_t yc, int64_t inner,
            bool parallel) {
  auto body = [&](int64_t e0, int64_t e1) {
    for_segments(parts, yc, inner, e0, e1, [&](size_t i, int64_t po, int64_t wo, int64_t cnt) {
      std::memcpy(y + wo, parts[i].data<T>() + po, sizeof(T) * static_cast<size_t>(cnt));
    });
  };
  const int64_t total = n * yc * inner;
  if (parallel)
    parallel_for(total, body, kGrain);
  else
    body(0, total);
}

template <typename T>
void scatter(const T* dy, std::span<Tensor> parts, int64_t n, int64_t yc, int64_t inner,
             bool parallel) {
  auto body = [&](int64_t e0, int64_t e1) {
    for_segments(parts, yc, inner, e0, e1, [&](size_t i, int64_t po, int64_t wo, int64_t cnt) {
      std::memcpy(parts[i].data<T>() + po, dy + wo, sizeof(T) * static_cast<size_t>(cnt));
    });
  };
  const int64_t total = n * yc * inner;
  if (parallel)
    parallel_for(total, body, kGrain);
  else
    body(0, total);
}

}  // namespace

Status concat_channels(std::span<const Tensor> xs, Tensor& y, KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool ref = p == KernelPath::kReference;
  GRASPRT_RETURN_IF_ERROR(check_parts("concat_channels", xs, y, "y", ref));
  if (y.dtype() == DType::kF64)
    gather<double>(xs, y.data<double>(), y.dim(0), y.dim(1), inner_of(y), false);
  else
    gather<float>(xs, y.data<float>(), y.dim(0), y.dim(1), inner_of(y), !ref);
  return Status::ok();
}

Status concat_channels_vjp(const Tensor& dy, std::span<Tensor> dxs, KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool ref = p == KernelPath::kReference;
  GRASPRT_RETURN_IF_ERROR(check_parts("concat_channels_vjp", dxs, dy, "dy", ref));
  if (dy.dtype() == DType::kF64)
    scatter<double>(dy.data<double>(), dxs, dy.dim(0), dy.dim(1), inner_of(dy), false);
  else
    scatter<float>(dy.data<float>(), dxs, dy.dim(0), dy.dim(1), inner_of(dy), !ref);
  return Status::ok();
}

}  // namespace grasprt::kernels
