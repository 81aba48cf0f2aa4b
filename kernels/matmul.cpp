#include "kernels/matmul.hpp"

#include <algorithm>
#include <string>

#include "engine/threads.hpp"
#include "kernels/gemm_driver.hpp"
#include "kernels/tensor_args.hpp"

namespace grasprt::kernels {
namespace {

constexpr const char* kOp = "batched_matmul";

struct Dims {
  int64_t batch, m, n, k;
};

// Checks a/b/c and returns the problem size.
Result<Dims> check_dims(const Tensor& a, const Tensor& b, bool ta, bool tb, bool ref) {
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(a, kOp, "a", ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(b, kOp, "b", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(a, b, kOp, "a", "b"));
  if (a.rank() < 2 || a.rank() != b.rank())
    return make_error(ErrorCode::kShapeMismatch, std::string(kOp) + ": a " + a.shape().to_string() +
                                                     " and b " + b.shape().to_string() +
                                                     " need the same rank >= 2");
  int64_t batch = 1;
  for (int i = 0; i < a.rank() - 2; ++i) {
    if (a.dim(i) != b.dim(i))
      return make_error(ErrorCode::kShapeMismatch, std::string(kOp) + ": batch dims of a " +
                                                       a.shape().to_string() + " and b " +
                                                       b.shape().to_string() + " differ");
    batch *= a.dim(i);
  }
  const int64_t m = ta ? a.dim(-1) : a.dim(-2), ka = ta ? a.dim(-2) : a.dim(-1);
  const int64_t kb = tb ? b.dim(-1) : b.dim(-2), n = tb ? b.dim(-2) : b.dim(-1);
  if (ka != kb)
    return make_error(ErrorCode::kShapeMismatch,
                      std::string(kOp) + ": op(a) of " + a.shape().to_string() +
                          " has K=" + std::to_string(ka) + " but op(b) of " +
                          b.shape().to_string() + " has K=" + std::to_string(kb));
  return Dims{batch, m, n, ka};
}

Shape matrix_shape(const Tensor& like, int64_t r, int64_t c) {
  Shape s = like.shape();
  s[s.rank() - 2] = r;
  s[s.rank() - 1] = c;
  return s;
}

// One strided operand per batch element: element (r, c) of matrix i.
template <typename T>
struct Operand {
  const T* base;
  int64_t batch_stride, rs, cs, rows, cols;
  BasicMatrixView<T> at(int64_t i) const { return {base + i * batch_stride, rows, cols, rs, cs}; }
};

// Operand for op(x) where x is [..., R, C] contiguous.
template <typename T>
Operand<T> operand(const Tensor& x, bool trans) {
  const int64_t r = x.dim(-2), c = x.dim(-1);
  if (trans) return {x.data<T>(), r * c, 1, c, c, r};
  return {x.data<T>(), r * c, c, 1, r, c};
}

// out[i] = A[i] B[i] for every batch element.
template <typename T>
Status run(const Operand<T>& a, const Operand<T>& b, T* out, int64_t batch, KernelPath path,
           ScratchArena* arena) {
  const int64_t m = a.rows, k = a.cols, n = b.cols;
  if (path == KernelPath::kReference) {
    for (int64_t i = 0; i < batch; ++i)
      GRASPRT_RETURN_IF_ERROR(gemm_ref(a.at(i), b.at(i), BasicGemmOutput<T>{out + i * m * n, n}));
    return Status::ok();
  }
  if constexpr (std::is_same_v<T, float>) {
    GRASPRT_ASSIGN_OR_RETURN(const GemmUkernel* uk, gemm_ukernel_for(path));
    const size_t need = gemm_driver_scratch_bytes(*uk, m, n, k, false, false, num_threads());
    AlignedBuffer own;
    GRASPRT_ASSIGN_OR_RETURN(std::byte * p, take_scratch(arena, need, &own, kOp));
    const int threads = num_threads();
    if (threads > 1 && (batch % threads == 0 || batch >= 4 * threads) &&
        batch * m * n * k >= (int64_t{1} << 18)) {
      // Whole matrices per thread: one fork/join for the batch instead of
      // one per matrix, and no operand packed by both threads. Each element
      // is still reduced in the same order, so results do not change.
      const size_t per = need / static_cast<size_t>(threads);
      parallel_for(threads, [&](int64_t t0, int64_t t1) {
        for (int64_t t = t0; t < t1; ++t) {
          float* a_buf = reinterpret_cast<float*>(p + static_cast<size_t>(t) * per);
          const size_t a_bytes = gemm_driver_scratch_bytes(*uk, m, n, k, false, true, 1);
          float* b_buf = reinterpret_cast<float*>(p + static_cast<size_t>(t) * per + a_bytes);
          const Range r = static_chunk(batch, static_cast<int>(t), threads);
          for (int64_t i = r.begin; i < r.end; ++i) {
            StridedX ha, hb;
            gemm_drive_range(*uk, 0, m, 0, n, k, strided_a(a.at(i), &ha, uk->transpose),
                             strided_b(b.at(i), &hb, uk->transpose), GemmOutput{out + i * m * n, n},
                             a_buf, b_buf);
          }
        }
      });
      return Status::ok();
    }
    for (int64_t i = 0; i < batch; ++i) {
      StridedX ha, hb;
      gemm_drive(*uk, m, n, k, strided_a(a.at(i), &ha, uk->transpose),
                 strided_b(b.at(i), &hb, uk->transpose), GemmOutput{out + i * m * n, n}, p);
    }
    return Status::ok();
  }
  return make_error(ErrorCode::kUnsupported, std::string(kOp) + ": fast paths are f32 only");
}

template <typename T>
Status forward_t(const Tensor& a, const Tensor& b, Tensor& c, bool ta, bool tb, const Dims& d,
                 KernelPath p, ScratchArena* s) {
  return run<T>(operand<T>(a, ta), operand<T>(b, tb), c.data<T>(), d.batch, p, s);
}

template <typename T>
Status vjp_t(const Tensor& a, const Tensor& b, const Tensor& dc, bool ta, bool tb, Tensor* da,
             Tensor* db, const Dims& d, KernelPath p, ScratchArena* s) {
  const Operand<T> oa = operand<T>(a, ta), ob = operand<T>(b, tb), odc = operand<T>(dc, false);
  auto t = [](Operand<T> o) {
    std::swap(o.rs, o.cs);
    std::swap(o.rows, o.cols);
    return o;
  };
  if (da) {  // d op(a) = dc op(b)^T  [M, K];  da = that, or its transpose ([K, M] = op(b) dc^T)
    if (!ta)
      GRASPRT_RETURN_IF_ERROR(run<T>(odc, t(ob), da->data<T>(), d.batch, p, s));
    else
      GRASPRT_RETURN_IF_ERROR(run<T>(ob, t(odc), da->data<T>(), d.batch, p, s));
  }
  if (db) {  // d op(b) = op(a)^T dc  [K, N];  db = that, or [N, K] = dc^T op(a)
    if (!tb)
      GRASPRT_RETURN_IF_ERROR(run<T>(t(oa), odc, db->data<T>(), d.batch, p, s));
    else
      GRASPRT_RETURN_IF_ERROR(run<T>(t(odc), oa, db->data<T>(), d.batch, p, s));
  }
  return Status::ok();
}

}  // namespace

Status batched_matmul(const Tensor& a, const Tensor& b, Tensor& c, bool trans_a, bool trans_b,
                      KernelPath path, ScratchArena* scratch) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool ref = p == KernelPath::kReference;
  GRASPRT_ASSIGN_OR_RETURN(const Dims d, check_dims(a, b, trans_a, trans_b, ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(c, kOp, "c", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(a, c, kOp, "a", "c"));
  GRASPRT_RETURN_IF_ERROR(check_shape(c, matrix_shape(a, d.m, d.n), kOp, "c"));
  if (a.dtype() == DType::kF64) return forward_t<double>(a, b, c, trans_a, trans_b, d, p, scratch);
  return forward_t<float>(a, b, c, trans_a, trans_b, d, p, scratch);
}

Status batched_matmul_vjp(const Tensor& a, const Tensor& b, const Tensor& dc, bool trans_a,
                          bool trans_b, Tensor* da, Tensor* db, KernelPath path,
                          ScratchArena* scratch) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, resolve_path(path));
  const bool ref = p == KernelPath::kReference;
  GRASPRT_ASSIGN_OR_RETURN(const Dims d, check_dims(a, b, trans_a, trans_b, ref));
  GRASPRT_RETURN_IF_ERROR(check_float_tensor(dc, kOp, "dc", ref));
  GRASPRT_RETURN_IF_ERROR(check_same_dtype(a, dc, kOp, "a", "dc"));
  GRASPRT_RETURN_IF_ERROR(check_shape(dc, matrix_shape(a, d.m, d.n), kOp, "dc"));
  if (da) {
    GRASPRT_RETURN_IF_ERROR(check_float_tensor(*da, kOp, "da", ref));
    GRASPRT_RETURN_IF_ERROR(check_same_dtype(a, *da, kOp, "a", "da"));
    GRASPRT_RETURN_IF_ERROR(check_shape(*da, a.shape(), kOp, "da"));
  }
  if (db) {
    GRASPRT_RETURN_IF_ERROR(check_float_tensor(*db, kOp, "db", ref));
    GRASPRT_RETURN_IF_ERROR(check_same_dtype(b, *db, kOp, "b", "db"));
    GRASPRT_RETURN_IF_ERROR(check_shape(*db, b.shape(), kOp, "db"));
  }
  if (a.dtype() == DType::kF64)
    return vjp_t<double>(a, b, dc, trans_a, trans_b, da, db, d, p, scratch);
  return vjp_t<float>(a, b, dc, trans_a, trans_b, da, db, d, p, scratch);
}

size_t batched_matmul_scratch_bytes(int64_t m, int64_t n, int64_t k, KernelPath path) {
  const int64_t big = std::max({m, n, k});
  // Each call packs at most a (big x big) problem's blocks; two calls in the VJP.
  return 2 * gemm_scratch_bytes(big, big, big, false, false, path);
}

}  // namespace grasprt::kernels
