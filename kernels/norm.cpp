#include "kernels/norm.hpp"

#include <cmath>
#include <string>

#include "engine/threads.hpp"
#include "kernels/op_checks.hpp"
#include "kernels/x86/norm_x86.hpp"

namespace grasprt::kernels {
namespace {

// Rows of cg channels x s elements (see norm_body.inc); reference in the
// tensor's precision with double accumulation.
template <typename T>
void ref_rows(const T* x, T* y, const T* gamma, const T* beta, int64_t r0, int64_t r1,
              int64_t groups, int64_t cg, int64_t s, double eps, bool silu, T* stats) {
  const int64_t m = cg * s;
  for (int64_t r = r0; r < r1; ++r) {
    const T* xr = x + r * m;
    double sum = 0, sq = 0;
    for (int64_t i = 0; i < m; ++i) sum += xr[i];
    const double mean = sum / static_cast<double>(m);
    for (int64_t i = 0; i < m; ++i) sq += (xr[i] - mean) * (xr[i] - mean);
    const double rstd = 1.0 / std::sqrt(sq / static_cast<double>(m) + eps);
    if (stats) {
      stats[2 * r] = static_cast<T>(mean);
      stats[2 * r + 1] = static_cast<T>(rstd);
    }
    const int64_t c0 = (r % groups) * cg;
    for (int64_t c = 0; c < cg; ++c) {
      const double g = gamma ? static_cast<double>(gamma[c0 + c]) : 1.0,
                   b = beta ? static_cast<double>(beta[c0 + c]) : 0.0;
      for (int64_t i = 0; i < s; ++i) {
        double z = (xr[c * s + i] - mean) * rstd * g + b;
        if (silu) z = z / (1.0 + std::exp(-z));
        y[r * m + c * s + i] = static_cast<T>(z);
      }
    }
  }
}

template <typename T>
void ref_rows_vjp(const T* x, const T* gamma, const T* beta, const T* dy, T* dx, int64_t r0,
                  int64_t r1, int64_t groups, int64_t cg, int64_t s, double eps, bool silu) {
  const int64_t m = cg * s;
  for (int64_t r = r0; r < r1; ++r) {
    const T* xr = x + r * m;
    double sum = 0, sq = 0;
    for (int64_t i = 0; i < m; ++i) sum += xr[i];
    const double mean = sum / static_cast<double>(m);
    for (int64_t i = 0; i < m; ++i) sq += (xr[i] - mean) * (xr[i] - mean);
    const double rstd = 1.0 / std::sqrt(sq / static_cast<double>(m) + eps);
    const int64_t c0 = (r % groups) * cg;
    double sg = 0, sgx = 0;
    for (int64_t c = 0; c < cg; ++c) {
      const double ga = gamma ? static_cast<double>(gamma[c0 + c]) : 1.0,
                   b = beta ? static_cast<double>(beta[c0 + c]) : 0.0;
      for (int64_t i = 0; i < s; ++i) {
        const int64_t k = c * s + i;
        const double xh = (xr[k] - mean) * rstd;
        double d = dy[r * m + k];
        if (silu) {
          const double z = xh * ga + b, sg_ = 1.0 / (1.0 + std::exp(-z));
          d *= sg_ * (1.0 + z * (1.0 - sg_));
        }
        d *= ga;
        sg += d;
        sgx += d * xh;
        dx[r * m + k] = static_cast<T>(d);
      }
    }
    const double mg = sg / static_cast<double>(m), mgx = sgx / static_cast<double>(m);
    for (int64_t k = 0; k < m; ++k) {
      const double xh = (xr[k] - mean) * rstd;
      dx[r * m + k] = static_cast<T>(rstd * (static_cast<double>(dx[r * m + k]) - mg - xh * mgx));
    }
  }
}

struct Layout {
  int64_t rows, groups, cg, s;
};

// Team schedule for group-norm rows too large for one core's L2 (the VAE's
// 4 channels x 256^2 = 1 MiB groups): instead of one thread per row, whose
// second pass then re-reads the row from L3/DRAM, the whole team works on one
// row at a time, each thread on a contiguous part of it (its statistics
// chunks), so the part it normalises was read by the statistics pass a
// moment before and is still in its L2: DRAM sees x once. The chunk
// statistics are merged in chunk order by every thread (a team barrier
// between), so the statistics and the output are the bits of the one-thread
// schedule. Measured in session 6 (docs/kernels-ops.md).
constexpr int64_t kTeamRowBytes = int64_t{512} << 10;
constexpr int64_t kTeamMaxChunks = 512;  // rows up to 2M elements (8 MiB)
using x86::ChanMerge;
using x86::ChunkStat;
using x86::kNormStatChunk;
using x86::VjpChunkSums;

int64_t n_chunks(int64_t m) {
  return (m + kNormStatChunk - 1) / kNormStatChunk;
}
bool team_rows(const Layout& l, KernelPath p) {
  const int64_t m = l.cg * l.s;
  return (p == KernelPath::kAvx512 || p == KernelPath::kAvx2) && l.s > 1 && num_threads() > 1 &&
         m * static_cast<int64_t>(sizeof(float)) >= kTeamRowBytes && n_chunks(m) <= kTeamMaxChunks;
}

struct TeamFns {
  decltype(&x86::avx512::chunk_stats) chunk_stats;
  decltype(&x86::avx512::merge_chunks) merge_chunks;
  decltype(&x86::avx512::finish_stats) finish_stats;
  decltype(&x86::avx512::affine_range) affine_range;
  decltype(&x86::avx512::vjp_given_chunk_sums) vjp_chunk_sums;
  decltype(&x86::avx512::vjp_final_range) vjp_final_range;
  decltype(&x86::avx512::silu_vjp_chunk_pass1) silu_pass1;
  decltype(&x86::avx512::silu_vjp_final_range) silu_final_range;
};
TeamFns team_fns(KernelPath p) {
  if (p == KernelPath::kAvx512)
    return {x86::avx512::chunk_stats,          x86::avx512::merge_chunks,
            x86::avx512::finish_stats,         x86::avx512::affine_range,
            x86::avx512::vjp_given_chunk_sums, x86::avx512::vjp_final_range,
            x86::avx512::silu_vjp_chunk_pass1, x86::avx512::silu_vjp_final_range};
  return {x86::avx2::chunk_stats,          x86::avx2::merge_chunks,
          x86::avx2::finish_stats,         x86::avx2::affine_range,
          x86::avx2::vjp_given_chunk_sums, x86::avx2::vjp_final_range,
          x86::avx2::silu_vjp_chunk_pass1, x86::avx2::silu_vjp_final_range};
}

void team_forward(const TeamFns& f, const Layout& l, const float* x, float* y, const float* gamma,
                  const float* beta, float eps, bool silu, bool stream, float* stats) {
  const int64_t m = l.cg * l.s, nch = n_chunks(m);
  ChunkStat slots[2][kTeamMaxChunks];  // by row parity: no second barrier per row
  parallel_region(num_threads(), [&](int rank, int team) {
    const Range part = static_chunk(nch, rank, team);
    for (int64_t r = 0; r < l.rows; ++r) {
      const float* xr = x + r * m;
      ChunkStat* sl = slots[r & 1];
      f.chunk_stats(xr, m, part.begin, part.end, sl + part.begin);
      team_barrier();
      ChanMerge mg;
      f.merge_chunks(sl, nch, &mg);
      float mean, rstd;
      f.finish_stats(mg, m, eps, &mean, &rstd);
      if (stats && rank == 0) {
        stats[2 * r] = mean;
        stats[2 * r + 1] = rstd;
      }
      const int64_t c0 = (r % l.groups) * l.cg;
      // the next row's part is prefetched during this pass: its DRAM reads
      // then overlap this pass's compute (the SiLU) instead of following it
      const int64_t pf = r + 1 < l.rows ? m : 0;
      f.affine_range(xr, y + r * m, gamma ? gamma + c0 : nullptr, beta ? beta + c0 : nullptr, l.cg,
                     l.s, part.begin * kNormStatChunk, std::min(m, part.end * kNormStatChunk), mean,
                     rstd, silu, stream, pf);
    }
  });
}

// The GN + SiLU VJP (s % kNormStatChunk == 0); without saved statistics
// they are recomputed by the team first (row_stats's bits, so the result is
// the same with or without them).
void team_vjp_silu(const TeamFns& f, const Layout& l, const float* x, const float* dy, float* dx,
                   const float* gamma, const float* beta, const float* stats, float eps,
                   bool stream) {
  const int64_t m = l.cg * l.s, nch = m / kNormStatChunk;
  VjpChunkSums slots[2][kTeamMaxChunks];
  ChunkStat cstats[kTeamMaxChunks];
  parallel_region(num_threads(), [&](int rank, int team) {
    const Range part = static_chunk(nch, rank, team);
    for (int64_t r = 0; r < l.rows; ++r) {
      const int64_t c0 = (r % l.groups) * l.cg;
      const float* gr = gamma ? gamma + c0 : nullptr;
      const float* br = beta ? beta + c0 : nullptr;
      float mean, rstd;
      if (stats) {
        mean = stats[2 * r];
        rstd = stats[2 * r + 1];
      } else {
        // cstats is reused per row: the barrier after pass 1 below keeps a
        // thread from overwriting it before the other one has merged it
        f.chunk_stats(x + r * m, m, part.begin, part.end, cstats + part.begin);
        team_barrier();
        ChanMerge mg;
        f.merge_chunks(cstats, nch, &mg);
        f.finish_stats(mg, m, eps, &mean, &rstd);
      }
      VjpChunkSums* sl = slots[r & 1];
      f.silu_pass1(x + r * m, dy + r * m, dx + r * m, gr, br, l.s, mean, rstd, part.begin, part.end,
                   sl + part.begin);
      team_barrier();
      double sg = 0, sgx = 0;
      for (int64_t k = 0; k < nch; ++k) {
        sg += sl[k].a;
        sgx += sl[k].bc;
      }
      f.silu_final_range(x + r * m, dx + r * m, gr, l.cg, l.s, part.begin * kNormStatChunk,
                         part.end * kNormStatChunk, mean, rstd, sg, sgx, stream);
    }
  });
}

// The plain VJP with saved statistics (s % kNormStatChunk == 0).
void team_vjp_plain(const TeamFns& f, const Layout& l, const float* x, const float* dy, float* dx,
                    const float* gamma, const float* stats, bool stream) {
  const int64_t m = l.cg * l.s, nch = m / kNormStatChunk;
  VjpChunkSums slots[2][kTeamMaxChunks];
  parallel_region(num_threads(), [&](int rank, int team) {
    const Range part = static_chunk(nch, rank, team);
    for (int64_t r = 0; r < l.rows; ++r) {
      const float* xr = x + r * m;
      const float* dyr = dy + r * m;
      const float* gr = gamma ? gamma + (r % l.groups) * l.cg : nullptr;
      VjpChunkSums* sl = slots[r & 1];
      f.vjp_chunk_sums(xr, dyr, gr, l.s, stats[2 * r], part.begin, part.end, sl + part.begin);
      team_barrier();
      double a = 0, bc = 0;
      for (int64_t k = 0; k < nch; ++k) {
        a += sl[k].a;
        bc += sl[k].bc;
      }
      f.vjp_final_range(xr, dyr, dx + r * m, gr, l.cg, l.s, part.begin * kNormStatChunk,
                        part.end * kNormStatChunk, stats[2 * r], stats[2 * r + 1], a, bc, stream);
    }
  });
}

Status check_affine(const char* op, const Tensor& x, const Tensor& t, const char* name, int64_t c) {
  if (!t.defined() || t.raw() == nullptr) return Status::ok();
  GRASPRT_RETURN_IF_ERROR(detail::check_float(op, name, t));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape(op, name, t, Shape{c}));
  if (t.dtype() != x.dtype())
    return make_error(ErrorCode::kInvalidArgument,
                      std::string(op) + ": '" + name + "' dtype differs from 'x'");
  return Status::ok();
}

template <typename T>
const T* opt_ptr(const Tensor& t) {
  return t.defined() && t.raw() != nullptr ? t.data<T>() : nullptr;
}

// stats_out: the forward's per-row [mean, rstd]; stats_in: the VJP's saved
// ones (the reference paths recompute).
Status run_norm(const char* op, const Layout& l, const Tensor& x, const Tensor& gamma,
                const Tensor& beta, double eps, bool silu, const Tensor* dy, Tensor& out,
                KernelPath path, Tensor* stats_out = nullptr, const Tensor* stats_in = nullptr) {
  GRASPRT_ASSIGN_OR_RETURN(const KernelPath p, detail::path_for(x.dtype(), path));
  (void)op;
  const int64_t grain = std::max<int64_t>(1, 4096 / std::max<int64_t>(1, l.cg * l.s));
  if (x.dtype() == DType::kF64) {
    if (dy)
      ref_rows_vjp(x.data<double>(), opt_ptr<double>(gamma), opt_ptr<double>(beta),
                   dy->data<double>(), out.data<double>(), 0, l.rows, l.groups, l.cg, l.s, eps,
                   silu);
    else
      ref_rows(x.data<double>(), out.data<double>(), opt_ptr<double>(gamma), opt_ptr<double>(beta),
               0, l.rows, l.groups, l.cg, l.s, eps, silu,
               stats_out ? stats_out->data<double>() : nullptr);
    return Status::ok();
  }
  float* so = stats_out ? stats_out->data<float>() : nullptr;
  const float* si = stats_in ? stats_in->data<float>() : nullptr;
  const float* xp = x.data<float>();
  const float* g = opt_ptr<float>(gamma);
  const float* b = opt_ptr<float>(beta);
  float* o = out.data<float>();
  const float* d = dy ? dy->data<float>() : nullptr;
  const float epsf = static_cast<float>(eps);
  // Outputs this large leave the caches anyway: write them with streaming
  // stores rather than read each line for ownership first.
  constexpr int64_t kStreamBytes = int64_t{16} << 20;
  const bool stream = out.numel() * static_cast<int64_t>(sizeof(float)) >= kStreamBytes;
  auto body = [&](int64_t r0, int64_t r1) {
    switch (p) {
      case KernelPath::kReference:
      case KernelPath::kScalar:
        if (d)
          ref_rows_vjp(xp, g, b, d, o, r0, r1, l.groups, l.cg, l.s, eps, silu);
        else
          ref_rows(xp, o, g, b, r0, r1, l.groups, l.cg, l.s, eps, silu, so);
        break;
      case KernelPath::kAvx2:
        if (d)
          x86::avx2::norm_rows_vjp(xp, g, b, d, o, r0, r1, l.groups, l.cg, l.s, epsf, silu, stream,
                                   si);
        else
          x86::avx2::norm_rows(xp, o, g, b, r0, r1, l.groups, l.cg, l.s, epsf, silu, stream, so);
        break;
      default:
        if (d)
          x86::avx512::norm_rows_vjp(xp, g, b, d, o, r0, r1, l.groups, l.cg, l.s, epsf, silu,
                                     stream, si);
        else
          x86::avx512::norm_rows(xp, o, g, b, r0, r1, l.groups, l.cg, l.s, epsf, silu, stream, so);
        break;
    }
  };
  if (team_rows(l, p) && !d) {
    team_forward(team_fns(p), l, xp, o, g, b, epsf, silu, stream, so);
  } else if (team_rows(l, p) && silu && l.s % kNormStatChunk == 0) {
    team_vjp_silu(team_fns(p), l, xp, d, o, g, b, si, epsf, stream);
  } else if (team_rows(l, p) && si && l.s % kNormStatChunk == 0) {
    team_vjp_plain(team_fns(p), l, xp, d, o, g, si, stream);
  } else if (p == KernelPath::kReference) {
    body(0, l.rows);
  } else {
    parallel_for(l.rows, body, grain);
  }
  return Status::ok();
}

Result<Layout> gn_layout(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                         const GroupNormParams& p) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "x", x));
  if (x.rank() < 2)
    return make_error(ErrorCode::kShapeMismatch,
                      "group_norm: 'x' must be (N, C, ...), got " + x.shape().to_string());
  const int64_t c = x.dim(1);
  if (p.groups <= 0 || c % p.groups != 0)
    return make_error(ErrorCode::kInvalidArgument, "group_norm: " + std::to_string(c) +
                                                       " channels do not split into " +
                                                       std::to_string(p.groups) + " groups");
  if (!(p.eps >= 0)) return make_error(ErrorCode::kInvalidArgument, "group_norm: eps must be >= 0");
  GRASPRT_RETURN_IF_ERROR(check_affine("group_norm", x, gamma, "gamma", c));
  GRASPRT_RETURN_IF_ERROR(check_affine("group_norm", x, beta, "beta", c));
  int64_t s = 1;
  for (int i = 2; i < x.rank(); ++i) s *= x.dim(i);
  return Layout{x.dim(0) * p.groups, p.groups, c / p.groups, s};
}

Result<Layout> ln_layout(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "x", x));
  if (x.rank() < 1 || x.dim(-1) == 0)
    return make_error(ErrorCode::kShapeMismatch,
                      "layer_norm: 'x' must be (..., C) with C > 0, got " + x.shape().to_string());
  if (!(eps >= 0)) return make_error(ErrorCode::kInvalidArgument, "layer_norm: eps must be >= 0");
  const int64_t c = x.dim(-1);
  GRASPRT_RETURN_IF_ERROR(check_affine("layer_norm", x, gamma, "gamma", c));
  GRASPRT_RETURN_IF_ERROR(check_affine("layer_norm", x, beta, "beta", c));
  return Layout{x.numel() / c, 1, c, 1};
}

Status check_stats(const Tensor& x, const Tensor& stats, const Layout& l, bool out) {
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "stats", stats, out));
  GRASPRT_RETURN_IF_ERROR(detail::check_shape("group_norm", "stats", stats, Shape{l.rows, 2}));
  if (stats.dtype() != x.dtype())
    return make_error(ErrorCode::kInvalidArgument, "group_norm: 'stats' dtype differs from 'x'");
  return Status::ok();
}

}  // namespace

Status group_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                  const GroupNormParams& p, Tensor& y, KernelPath path, Tensor* stats) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, gn_layout(x, gamma, beta, p));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("group_norm", "x", x, "y", y));
  if (stats) GRASPRT_RETURN_IF_ERROR(check_stats(x, *stats, l, true));
  return run_norm("group_norm", l, x, gamma, beta, p.eps, p.silu, nullptr, y, path, stats);
}

Status group_norm_vjp(const Tensor& x, const Tensor& gamma, const Tensor& beta,
                      const GroupNormParams& p, const Tensor& dy, Tensor& dx, KernelPath path,
                      const Tensor* stats) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, gn_layout(x, gamma, beta, p));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("group_norm", "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("group_norm", "x", x, "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("group_norm", "x", x, "dx", dx));
  if (stats) GRASPRT_RETURN_IF_ERROR(check_stats(x, *stats, l, false));
  return run_norm("group_norm", l, x, gamma, beta, p.eps, p.silu, &dy, dx, path, nullptr, stats);
}

Status layer_norm(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps, Tensor& y,
                  KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, ln_layout(x, gamma, beta, eps));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "y", y, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("layer_norm", "x", x, "y", y));
  return run_norm("layer_norm", l, x, gamma, beta, eps, false, nullptr, y, path);
}

Status layer_norm_vjp(const Tensor& x, const Tensor& gamma, const Tensor& beta, double eps,
                      const Tensor& dy, Tensor& dx, KernelPath path) {
  GRASPRT_ASSIGN_OR_RETURN(const Layout l, ln_layout(x, gamma, beta, eps));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_float("layer_norm", "dx", dx, true));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("layer_norm", "x", x, "dy", dy));
  GRASPRT_RETURN_IF_ERROR(detail::check_same_shape("layer_norm", "x", x, "dx", dx));
  return run_norm("layer_norm", l, x, gamma, beta, eps, false, &dy, dx, path);
}

}  // namespace grasprt::kernels
