// Reference GEMM through Eigen (its own blocked product, independent of the
// packed microkernels).
#include <string>

// Eigen's AVX-512 packet code trips GCC 12's -Wmaybe-uninitialized on
// _mm512_undefined_ps(); the warning is a false positive inside Eigen.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <Eigen/Core>

#include "kernels/gemm.hpp"

namespace grasprt::kernels {
namespace {

template <typename T>
Status check_ref(const BasicMatrixView<T>& a, const BasicMatrixView<T>& b,
                 const BasicGemmOutput<T>& c) {
  if (a.rows < 0 || a.cols < 0 || b.rows < 0 || b.cols < 0)
    return make_error(ErrorCode::kInvalidArgument, "gemm_ref: negative size");
  if (a.cols != b.rows)
    return make_error(ErrorCode::kShapeMismatch, "gemm: A has " + std::to_string(a.cols) +
                                                     " columns but B has " +
                                                     std::to_string(b.rows) + " rows");
  if (c.ldc < b.cols) return make_error(ErrorCode::kInvalidArgument, "gemm_ref: ldc < N");
  return Status::ok();
}

template <typename T>
Status gemm_ref_t(const BasicMatrixView<T>& a, const BasicMatrixView<T>& b,
                  const BasicGemmOutput<T>& c) {
  GRASPRT_RETURN_IF_ERROR(check_ref(a, b, c));
  using Mat = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  using Strides = Eigen::Stride<Eigen::Dynamic, Eigen::Dynamic>;
  const int64_t m = a.rows, n = b.cols;
  if (m == 0 || n == 0) return Status::ok();
  Mat prod(m, n);
  if (a.cols == 0) {
    prod.setZero();
  } else {
    Eigen::Map<const Mat, 0, Strides> ea(a.data, a.rows, a.cols,
                                         Strides(a.row_stride, a.col_stride));
    Eigen::Map<const Mat, 0, Strides> eb(b.data, b.rows, b.cols,
                                         Strides(b.row_stride, b.col_stride));
    prod.noalias() = ea * eb;
  }
  for (int64_t i = 0; i < m; ++i) {
    T* ci = c.data + i * c.ldc;
    for (int64_t j = 0; j < n; ++j) {
      T v = prod(i, j);
      if (c.accumulate) {
        v += ci[j];
      } else {
        if (c.row_bias) v += c.row_bias[i];
        if (c.col_bias) v += c.col_bias[j];
      }
      ci[j] = v;
    }
  }
  return Status::ok();
}

}  // namespace

Status gemm_ref(const BasicMatrixView<float>& a, const BasicMatrixView<float>& b,
                const BasicGemmOutput<float>& c) {
  return gemm_ref_t(a, b, c);
}
Status gemm_ref(const BasicMatrixView<double>& a, const BasicMatrixView<double>& b,
                const BasicGemmOutput<double>& c) {
  return gemm_ref_t(a, b, c);
}

}  // namespace grasprt::kernels
