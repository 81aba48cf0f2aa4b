#include "kernels/elementwise.hpp"

#include <algorithm>
#include <array>
#include <cstring>
#include <string>
#include <type_traits>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"
#include "kernels/x86/elementwise_x86.hpp"

namespace grasprt::kernels {
namespace {

// Outputs at least this large leave the caches anyway: the AVX paths write
// them with non-temporal stores (no read for ownership of the output lines,
// a third of a binary op's traffic at the VAE's 32-MiB maps; measured in
// session 6, docs/kernels-ops.md).
constexpr int64_t kStreamBytes = int64_t{16} << 20;
bool stream_bytes(int64_t numel) {
  return numel * static_cast<int64_t>(sizeof(float)) >= kStreamBytes;
}

// The ISA span kernels for f32 on the AVX paths (null: the portable loops).
struct Isa {
  void (*span)(BinaryOp, const float*, int64_t, const float*, int64_t, float*, int64_t, bool);
  void (*copy)(const float*, float*, int64_t, bool);
  float (*sum)(const float*, int64_t);
  float (*copy_sum)(const float*, float*, int64_t, bool);
};
Isa isa_for(KernelPath p) {
  if (p == KernelPath::kAvx512)
    return {x86::avx512::f32_binary_span, x86::avx512::f32_copy, x86::avx512::f32_sum,
            x86::avx512::f32_copy_sum};
  if (p == KernelPath::kAvx2)
    return {x86::avx2::f32_binary_span, x86::avx2::f32_copy, x86::avx2::f32_sum,
            x86::avx2::f32_copy_sum};
  return {nullptr, nullptr, nullptr, nullptr};
}

// Output dims with per-operand element strides (0 where broadcast),
// adjacent dims merged when both operands allow it.
struct Plan {
  int rank = 0;
  std::array<int64_t, kMaxRank> n{}, sa{}, sb{};
};

Plan make_plan(const Shape& out, const Shape& a, const Shape& b) {
  Plan raw;
  raw.rank = out.rank();
  int64_t ra = 1, rb = 1;
  for (int i = out.rank() - 1; i >= 0; --i) {
    const int ia = i - (out.rank() - a.rank()), ib = i - (out.rank() - b.rank());
    const int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    raw.n[static_cast<size_t>(i)] = out[i];
    raw.sa[static_cast<size_t>(i)] = da == 1 ? 0 : ra;
    raw.sb[static_cast<size_t>(i)] = db == 1 ? 0 : rb;
    ra *= da;
    rb *= db;
  }
  Plan p;  // merge dims (from the right) whose strides continue each other
  for (int i = 0; i < raw.rank; ++i) {
    const size_t s = static_cast<size_t>(i);
    if (raw.n[s] == 1) continue;
    if (p.rank > 0) {
      const size_t l = static_cast<size_t>(p.rank - 1);
      const bool ca = p.sa[l] == raw.sa[s] * raw.n[s];
      const bool cb = p.sb[l] == raw.sb[s] * raw.n[s];
      if (ca && cb) {
        p.n[l] *= raw.n[s];
        p.sa[l] = raw.sa[s];
        p.sb[l] = raw.sb[s];
        continue;
      }
    }
    p.n[static_cast<size_t>(p.rank)] = raw.n[s];
    p.sa[static_cast<size_t>(p.rank)] = raw.sa[s];
    p.sb[static_cast<size_t>(p.rank)] = raw.sb[s];
    ++p.rank;
  }
  if (p.rank == 0) {
    p.rank = 1;
    p.n[0] = 1;
  }
  return p;
}

// Offsets of row `r` (all dims but the last) in a and b.
inline void row_offsets(const Plan& p, int64_t r, int64_t* oa, int64_t* ob) {
  *oa = 0;
  *ob = 0;
  for (int i = p.rank - 2; i >= 0; --i) {
    const size_t s = static_cast<size_t>(i);
    const int64_t idx = r % p.n[s];
    r /= p.n[s];
    *oa += idx * p.sa[s];
    *ob += idx * p.sb[s];
  }
}

// Work items are (row, column chunk) pairs so that a single long row (equal
// shapes merge into one) still spreads over the threads.
template <typename T>
void run_rows(BinaryOp op, const Plan& p, const T* a, const T* b, T* o, int64_t w0, int64_t w1,
              int64_t chunks, const Isa& isa, bool stream) {
  const size_t l = static_cast<size_t>(p.rank - 1);
  const int64_t len = p.n[l], sa = p.sa[l], sb = p.sb[l];
  const int64_t cw = (len + chunks - 1) / chunks;
  for (int64_t w = w0; w < w1; ++w) {
    const int64_t r = w / chunks, c0 = (w % chunks) * cw;
    const int64_t n = std::min(len, c0 + cw) - c0;
    if (n <= 0) continue;
    int64_t oa, ob;
    row_offsets(p, r, &oa, &ob);
    const T* ar = a + oa + c0 * sa;
    const T* br = b + ob + c0 * sb;
    T* orow = o + r * len + c0;
    if constexpr (std::is_same_v<T, float>) {
      if (isa.span) {
        isa.span(op, ar, sa, br, sb, orow, n, stream);
        continue;
      }
    }
    // separate loops per stride pattern so each one vectorises
    if (op == BinaryOp::kAdd) {
      if (sa == 1 && sb == 1)
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[i] + br[i];
      else if (sa == 1)
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[i] + br[0];
      else if (sb == 1)
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[0] + br[i];
      else
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[0] + br[0];
    } else {
      if (sa == 1 && sb == 1)
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[i] * br[i];
      else if (sa == 1)
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[i] * br[0];
      else if (sb == 1)
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[0] * br[i];
      else
        for (int64_t i = 0; i < n; ++i) orow[i] = ar[0] * br[0];
    }
  }
}

// Reference: one multi-index walk over the output, no merging.
template <typename T>
void ref_binary(BinaryOp op, const Shape& os, const Shape& as, const Shape& bs, const T* a,
                const T* b, T* o) {
  const int64_t total = os.numel();
  for (int64_t e = 0; e < total; ++e) {
    int64_t rem = e, ia = 0, ib = 0, ma = 1, mb = 1;
    for (int i = os.rank() - 1; i >= 0; --i) {
      const int64_t idx = rem % os[i];
      rem /= os[i];
      const int ka = i - (os.rank() - as.rank()), kb = i - (os.rank() - bs.rank());
      if (ka >= 0) {
        ia += (as[ka] == 1 ? 0 : idx) * ma;
        ma *= as[ka];
      }
      if (kb >= 0) {
        ib += (bs[kb] == 1 ? 0 : idx) * mb;
        mb *= bs[kb];
      }
    }
    o[e] = op == BinaryOp::kAdd ? a[ia] + b[ib] : a[ia] * b[ib];
  }
}

// d(operand x) = sum over broadcast positions of dout (* other) (reference
// order: output order, accumulate in the tensor's precision).
template <typename T>
void ref_reduce_grad(BinaryOp op, const Shape& os, const Shape& xs, const Shape& ys, const T* y,
                     const T* dout, T* dx) {
  std::memset(dx, 0, sizeof(T) * static_cast<size_t>(xs.numel()));
  const int64_t total = os.numel();
  for (int64_t e = 0; e < total; ++e) {
    int64_t rem = e, ix = 0, iy = 0, mx = 1, my = 1;
    for (int i = os.rank() - 1; i >= 0; --i) {
      const int64_t idx = rem % os[i];
      rem /= os[i];
      const int kx = i - (os.rank() - xs.rank()), ky = i - (os.rank() - ys.rank());
      if (kx >= 0) {
        ix += (xs[kx] == 1 ? 0 : idx) * mx;
        mx *= xs[kx];
      }
      if (ky >= 0) {
        iy += (ys[ky] == 1 ? 0 : idx) * my;
        my *= ys[ky];
      }
    }
    dx[ix] += op == BinaryOp::kAdd ? dout[e] : dout[e] * y[iy];
  }
}

// Sum of g[i] (add) or g[i] * y[i * sy] (mul) over i < n, with 16 fixed
// partial sums so the loop vectorises without reassociation flags; the
// combination order is fixed, so the result does not depend on threads.
template <typename T>
T row_sum(BinaryOp op, const T* g, const T* y, int64_t sy, int64_t n) {
  T acc[16] = {};
  int64_t i = 0;
  if (op == BinaryOp::kAdd) {
    for (; i + 16 <= n; i += 16)
      for (int j = 0; j < 16; ++j) acc[j] += g[i + j];
  } else if (sy == 1) {
    for (; i + 16 <= n; i += 16)
      for (int j = 0; j < 16; ++j) acc[j] += g[i + j] * y[i + j];
  }
  T tail = 0;
  for (; i < n; ++i) tail += op == BinaryOp::kAdd ? g[i] : g[i] * y[i * sy];
  for (int w = 8; w >= 1; w /= 2)
    for (int j = 0; j < w; ++j) acc[j] += acc[j + w];
  return acc[0] + tail;
}

// Fast broadcast reduction for dx (x = operand 'a' of the plan, y the other
// operand): the plan's leading dims split into kept ones (x varies) and
// reduced ones (x broadcast). Threads split dx elements (or, when x varies
// along the contiguous last dim, dx rows x column chunks); every dx element
// is summed by one thread over the reduced index space in a fixed order, so
// results are bit-identical for any thread count.
// copy_to (add only, x broadcast along the last dim, f32 on an AVX path:
// see reduce_fuses_copy): the other operand's gradient, dout's copy, is
// written in the same pass (each span of dout read once; stream: with
// non-temporal stores).
template <typename T>
void fast_reduce_grad(BinaryOp op, const Plan& p, const T* y, const T* dout, T* dx, const Isa& isa,
                      T* copy_to = nullptr, bool stream = false) {
  const int last = p.rank - 1;
  std::array<int64_t, kMaxRank> so{};
  so[static_cast<size_t>(last)] = 1;
  for (int i = last - 1; i >= 0; --i)
    so[static_cast<size_t>(i)] = so[static_cast<size_t>(i + 1)] * p.n[static_cast<size_t>(i + 1)];
  struct Dims {
    int rank = 0;
    std::array<int64_t, kMaxRank> n{}, so{}, sa{}, sb{};
    int64_t total = 1;
    // offsets of linear index k (row-major over these dims)
    void offsets(int64_t k, int64_t* o, int64_t* a, int64_t* b) const {
      *o = *a = *b = 0;
      for (int i = rank - 1; i >= 0; --i) {
        const size_t s = static_cast<size_t>(i);
        const int64_t idx = k % n[s];
        k /= n[s];
        *o += idx * so[s];
        *a += idx * sa[s];
        *b += idx * sb[s];
      }
    }
  } kept, red;
  for (int i = 0; i < last; ++i) {
    const size_t s = static_cast<size_t>(i);
    Dims& d = p.sa[s] != 0 ? kept : red;
    const size_t r = static_cast<size_t>(d.rank++);
    d.n[r] = p.n[s], d.so[r] = so[s], d.sa[r] = p.sa[s], d.sb[r] = p.sb[s];
    d.total *= p.n[s];
  }
  const size_t ls = static_cast<size_t>(last);
  const int64_t len = p.n[ls], sy = p.sb[ls];
  if (p.sa[ls] == 0) {  // x broadcast along the last dim: one dx element per kept index
    parallel_for(
        kept.total,
        [&](int64_t k0, int64_t k1) {
          for (int64_t k = k0; k < k1; ++k) {
            int64_t ko, ka, kb;
            kept.offsets(k, &ko, &ka, &kb);
            T s = 0;
            for (int64_t r = 0; r < red.total; ++r) {
              int64_t ro, ra, rb;
              red.offsets(r, &ro, &ra, &rb);
              if constexpr (std::is_same_v<T, float>) {
                if (copy_to) {
                  s += isa.copy_sum(dout + ko + ro, copy_to + ko + ro, len, stream);
                  continue;
                }
                if (isa.sum && op == BinaryOp::kAdd) {
                  s += isa.sum(dout + ko + ro, len);
                  continue;
                }
              }
              s += row_sum(op, dout + ko + ro, y + kb + rb, sy, len);
            }
            dx[ka] = s;
          }
        },
        std::max<int64_t>(1, (1 << 15) / std::max<int64_t>(1, red.total * len)));
    return;
  }
  // x varies along the last dim: dx rows of `len`, split into column chunks
  // when there are few rows (a per-channel vector broadcast over tokens).
  const int64_t chunks = kept.total < 8 ? std::max<int64_t>(1, std::min<int64_t>(len / 64, 8)) : 1;
  const int64_t cw = (len + chunks - 1) / chunks;
  parallel_for(
      kept.total * chunks,
      [&](int64_t w0, int64_t w1) {
        for (int64_t w = w0; w < w1; ++w) {
          const int64_t k = w / chunks, c0 = (w % chunks) * cw, c1 = std::min(len, c0 + cw);
          int64_t ko, ka, kb;
          kept.offsets(k, &ko, &ka, &kb);
          T* d = dx + ka;
          for (int64_t i = c0; i < c1; ++i) d[i] = 0;
          for (int64_t r = 0; r < red.total; ++r) {
            int64_t ro, ra, rb;
            red.offsets(r, &ro, &ra, &rb);
            const T* g = dout + ko + ro;
            const T* yr = y + kb + rb;
            if (op == BinaryOp::kAdd)
              for (int64_t i = c0; i < c1; ++i) d[i] += g[i];
            else if (sy == 1)
              for (int64_t i = c0; i < c1; ++i) d[i] += g[i] * yr[i];
            else
              for (int64_t i = c0; i < c1; ++i) d[i] += g[i] * yr[0];
          }
        }
      },
      std::max<int64_t>(1, (1 << 15) / std::max<int64_t>(1, red.total * cw)));
}

Status check_operands(const char* op, const Tensor& a, const Tensor& b, const Tensor& out,
                      const char* out_name, Shape* os) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "a", a));
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, "b", b));
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, out_name, out));
  if (a.dtype() != b.dtype() || a.dtype() != out.dtype())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": 'a', 'b' and '" + out_name + "' must have one dtype");
  GRASPRT_ASSIGN_OR_RETURN(*os, broadcast_shape(a.shape(), b.shape()));
  return detail::check_shape(op, out_name, out, *os);
}

template <typename T>
Status binary_t(BinaryOp op, const Tensor& a, const Tensor& b, Tensor& out, KernelPath p,
                const Shape& os) {
  const T* ap = a.data<T>();
  const T* bp = b.data<T>();
  T* op_ = out.data<T>();
  if (p == KernelPath::kReference) {
    ref_binary(op, os, a.shape(), b.shape(), ap, bp, op_);
    return Status::ok();
  }
  const Plan plan = make_plan(os, a.shape(), b.shape());
  const int64_t inner = plan.n[static_cast<size_t>(plan.rank - 1)];
  const int64_t rows = inner == 0 ? 0 : os.numel() / inner;
  constexpr int64_t kChunk = 1 << 15;  // elements per work item at least
  const int64_t chunks = std::max<int64_t>(1, inner / kChunk);
  const int64_t cw = inner == 0 ? 1 : (inner + chunks - 1) / chunks;
  const Isa isa = isa_for(p);
  const bool stream = stream_bytes(os.numel());
  parallel_for(
      rows * chunks,
      [&](int64_t w0, int64_t w1) { run_rows(op, plan, ap, bp, op_, w0, w1, chunks, isa, stream); },
      std::max<int64_t>(1, kChunk / std::max<int64_t>(cw, 1)));
  return Status::ok();
}

template <typename T>
void grad_for(BinaryOp op, const Shape& os, const Tensor& x, const Tensor& y, const Tensor& dout,
              Tensor& dx, KernelPath p) {
  const T* g = dout.data<T>();
  T* d = dx.data<T>();
  const int64_t n = os.numel();
  const Isa isa = isa_for(p);
  if (p != KernelPath::kReference && x.shape() == os && (op == BinaryOp::kAdd || y.shape() == os)) {
    // no reduction: the residual-add and same-shape-mul cases, in parallel
    if (op == BinaryOp::kAdd && static_cast<const void*>(d) == static_cast<const void*>(g))
      return;  // dx aliases dout: the identity VJP, nothing to copy
    const T* yp = y.data<T>();
    const bool stream = stream_bytes(n);
    parallel_for(
        n,
        [&](int64_t b0, int64_t b1) {
          if (op == BinaryOp::kAdd) {
            if constexpr (std::is_same_v<T, float>) {
              if (isa.copy) {
                isa.copy(g + b0, d + b0, b1 - b0, stream);
                return;
              }
            }
            std::memcpy(d + b0, g + b0, sizeof(T) * static_cast<size_t>(b1 - b0));
          } else {
            for (int64_t i = b0; i < b1; ++i) d[i] = g[i] * yp[i];
          }
        },
        1 << 15);
    return;
  }
  if (p == KernelPath::kReference) {
    if (op == BinaryOp::kAdd && static_cast<const void*>(d) == static_cast<const void*>(g))
      return;  // aliasing is only allowed without a reduction: dx == dout already
    ref_reduce_grad(op, os, x.shape(), y.shape(), y.data<T>(), g, d);
    return;
  }
  if (n == 0) {
    std::memset(d, 0, sizeof(T) * static_cast<size_t>(x.numel()));
    return;
  }
  fast_reduce_grad(op, make_plan(os, x.shape(), y.shape()), y.data<T>(), g, d, isa);
}

// The add VJP with one operand of the output's shape (its gradient: a copy
// of dout) and one broadcast along the output's last dim (the (1, C, 1, 1)
// bias over H x W: a per-element sum of dout's spans), as one pass over
// dout that writes the copy and sums each span (f32_copy_sum: the sums'
// bits are those of the separate reduction). False where it does not apply
// (the caller then runs the two gradients separately).
bool fused_add_vjp(BinaryOp op, const Shape& os, const Tensor& a, const Tensor& b,
                   const Tensor& dout, Tensor& da, Tensor& db, KernelPath p) {
  const Isa isa = isa_for(p);
  if (op != BinaryOp::kAdd || !isa.copy_sum || os.numel() == 0) return false;
  const bool a_full = a.shape() == os, b_full = b.shape() == os;
  if (a_full == b_full) return false;
  const Tensor& full = a_full ? a : b;  // copy gets dout
  const Tensor& red = a_full ? b : a;
  Tensor& dfull = a_full ? da : db;
  Tensor& dred = a_full ? db : da;
  if (dfull.raw() == dout.raw()) return false;  // aliased: nothing to copy
  const Plan plan = make_plan(os, red.shape(), full.shape());
  if (plan.sa[static_cast<size_t>(plan.rank - 1)] != 0) return false;
  fast_reduce_grad(op, plan, full.data<float>(), dout.data<float>(), dred.data<float>(), isa,
                   dfull.data<float>(), stream_bytes(os.numel()));
  return true;
}

// A gradient buffer that shares dout's storage is allowed only where the
// VJP is the identity (add, operand of the output's shape): dx = dout there.
Status check_alias(BinaryOp op, const char* name, const char* grad, const Tensor& x,
                   const Shape& os, const Tensor& dout, const Tensor* dx) {
  if (dx == nullptr || dx->raw() != dout.raw() || dout.raw() == nullptr) return Status::ok();
  if (op == BinaryOp::kAdd && x.shape() == os) return Status::ok();
  return make_error(ErrorCode::kInvalidArgument, std::string(name) + ": '" + grad +
                                                     "' may alias 'dout' only for add with an "
                                                     "operand of the output's shape " +
                                                     os.to_string() + " (got " +
                                                     x.shape().to_string() + ")");
}

}  // namespace

Result<Shape> broadcast_shape(const Shape& a, const Shape& b) {
  const int r = std::max(a.rank(), b.rank());
  Shape s = a.rank() >= b.rank() ? a : b;
  for (int i = 0; i < r; ++i) {
    const int ia = i - (r - a.rank()), ib = i - (r - b.rank());
    const int64_t da = ia >= 0 ? a[ia] : 1, db = ib >= 0 ? b[ib] : 1;
    if (da != db && da != 1 && db != 1)
      return make_error(ErrorCode::kShapeMismatch,
                        "shapes " + a.to_string() + " and " + b.to_string() +
                            " do not broadcast (dim " + std::to_string(i) + ": " +
                            std::to_string(da) + " vs " + std::to_string(db) + ")");
    s[i] = da == 1 ? db : da;
  }
  return s;
}

Status binary(BinaryOp op, const Tensor& a, const Tensor& b, Tensor& out, KernelPath path) {
  const char* name = op == BinaryOp::kAdd ? "add" : "mul";
  Shape os;
  GRASPRT_RETURN_IF_ERROR(check_operands(name, a, b, out, "out", &os));
  if (out.read_only())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(name) + ": output 'out' is read-only");
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(a.dtype(), path));
  return a.dtype() == DType::kF64 ? binary_t<double>(op, a, b, out, p, os)
                                  : binary_t<float>(op, a, b, out, p, os);
}

Status binary_vjp(BinaryOp op, const Tensor& a, const Tensor& b, const Tensor& dout, Tensor* da,
                  Tensor* db, KernelPath path) {
  const char* name = op == BinaryOp::kAdd ? "add" : "mul";
  Shape os;
  GRASPRT_RETURN_IF_ERROR(check_operands(name, a, b, dout, "dout", &os));
  if (da) GRASPRT_RETURN_IF_ERROR(detail::check_same_shape(name, "a", a, "da", *da));
  if (db) GRASPRT_RETURN_IF_ERROR(detail::check_same_shape(name, "b", b, "db", *db));
  GRASPRT_RETURN_IF_ERROR(check_alias(op, name, "da", a, os, dout, da));
  GRASPRT_RETURN_IF_ERROR(check_alias(op, name, "db", b, os, dout, db));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(a.dtype(), path));
  if (a.dtype() == DType::kF32 && da && db && fused_add_vjp(op, os, a, b, dout, *da, *db, p))
    return Status::ok();
  if (a.dtype() == DType::kF64) {
    if (da) grad_for<double>(op, os, a, b, dout, *da, p);
    if (db) grad_for<double>(op, os, b, a, dout, *db, p);
  } else {
    if (da) grad_for<float>(op, os, a, b, dout, *da, p);
    if (db) grad_for<float>(op, os, b, a, dout, *db, p);
  }
  return Status::ok();
}

Status scale(const Tensor& x, double s, Tensor& y, KernelPath path) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("scale", "x", x));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("scale", "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("scale", "x", x, "y", y));
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  const int64_t n = x.numel();
  if (x.dtype() == DType::kF64) {
    for (int64_t i = 0; i < n; ++i) y.data<double>()[i] = s * x.data<double>()[i];
    return Status::ok();
  }
  const float* xp = x.data<float>();
  float* yp = y.data<float>();
  const float sf = static_cast<float>(s);
  if (p == KernelPath::kReference) {
    for (int64_t i = 0; i < n; ++i) yp[i] = sf * xp[i];
  } else {
    parallel_for(
        n,
        [&](int64_t b0, int64_t b1) {
          for (int64_t i = b0; i < b1; ++i) yp[i] = sf * xp[i];
        },
        1 << 15);
  }
  return Status::ok();
}

}  // namespace grasprt::kernels
