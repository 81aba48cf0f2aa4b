// No fused multiply-add in this file: Open3D's (and NumPy's) FPFH round
// every product, and the role swap compares two cosines that are often
// within an ulp of each other (neighbours with near-identical PCA normals),
// so an FMA would flip the sign of phi for those pairs.
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
// no-math-errno lets sqrt vectorise (its arguments are sums of squares).
#pragma GCC optimize("fp-contract=off", "no-math-errno")
#endif

#include "models/registration/fpfh.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>

#include "engine/threads.hpp"

namespace grasprt::registration {
namespace {

int clamp_bin(double floored) {
  const int b = static_cast<int>(floored);
  return b < 0 ? 0 : (b > 10 ? 10 : b);
}

// n.d / len with Eigen's summation order ((x + y) + z).
double cosine(const Eigen::Vector3d& n, const Eigen::Vector3d& d, double len) {
  return (n.x() * d.x() + n.y() * d.y() + n.z() * d.z()) / len;
}

// Open3D swaps when acos|a1| > acos|a2|. acos is decreasing, but rounding
// merges neighbouring doubles (its slope is near -1 while its values are
// larger), and near-ties are common (neighbours with near-identical PCA
// normals); so the libm acos decides whenever the two are within ~1e-13.
bool swap_roles(double a1, double a2) {
  const double x1 = std::fabs(a1), x2 = std::fabs(a2);
  if (!(x1 < x2)) return false;
  if (x2 - x1 > 1e-13 * x2 && x2 > 1e-15 && x1 < 1 - 1e-12) return true;
  return std::acos(x1) > std::acos(x2);
}

constexpr double kPi = std::numbers::pi;

// The three SPFH bins (0..32) of a pair feature, Open3D's exact expressions
// (same rounding at bin edges).
void feature_bins(const Eigen::Vector3d& f, int* b) {
  b[0] = clamp_bin(std::floor(11 * (f(0) + kPi) / (2.0 * kPi)));
  b[1] = 11 + clamp_bin(std::floor(11 * (f(1) + 1.0) * 0.5));
  b[2] = 22 + clamp_bin(std::floor(11 * (f(2) + 1.0) * 0.5));
}

// atan(a) for a in [0, 1]: a * P(a^2), a degree-10 Chebyshev fit,
// |error| < 3e-10 rad.
inline double atan01(double a) {
  const double s = a * a;
  double r = 0.0010844927407620336;
  r = r * s - 0.0071661648496717731;
  r = r * s + 0.022203454826154601;
  r = r * s - 0.044273668181995428;
  r = r * s + 0.06710113984083188;
  r = r * s - 0.087961175560331006;
  r = r * s + 0.11053784753112834;
  r = r * s - 0.14279048416924087;
  r = r * s + 0.19999595854179508;
  r = r * s - 0.33333323665627229;
  r = r * s + 0.99999999961452579;
  return r * a;
}

// SoA neighbour data and per-pair results for one point's SPFH.
struct PairScratch {
  std::vector<double> px, py, pz, nx, ny, nz;
  std::vector<int> b0, b1, b2, exact;
  void resize(size_t m) {
    for (auto* v : {&px, &py, &pz, &nx, &ny, &nz}) v->resize(m);
    for (auto* v : {&b0, &b1, &b2, &exact}) v->resize(m);
  }
};

// Bins of the pairs (p, n) -> neighbours idx[0, m), vectorised. It performs
// pair_features' arithmetic in the same order (no FMA in this file, so
// every value is bit-identical) except atan2, which is approximated; pairs
// whose theta lands within 1e-7 (in bin units) of a bin edge, and near-tied
// role swaps (which need libm's acos), are redone by the scalar path, so
// the bins equal pair_features' for every pair.
void pair_bins(const PointCloud& cloud, const Eigen::Vector3d& p, const Eigen::Vector3d& n,
               const int* idx, int m, PairScratch* s) {
  s->resize(static_cast<size_t>(m));
  for (int j = 0; j < m; ++j) {
    const Eigen::Vector3d& q = cloud.points[static_cast<size_t>(idx[j])];
    const Eigen::Vector3d& qn = cloud.normals[static_cast<size_t>(idx[j])];
    s->px[static_cast<size_t>(j)] = q.x();
    s->py[static_cast<size_t>(j)] = q.y();
    s->pz[static_cast<size_t>(j)] = q.z();
    s->nx[static_cast<size_t>(j)] = qn.x();
    s->ny[static_cast<size_t>(j)] = qn.y();
    s->nz[static_cast<size_t>(j)] = qn.z();
  }
  const double p1x = p.x(), p1y = p.y(), p1z = p.z();
  const double n1x = n.x(), n1y = n.y(), n1z = n.z();
  const double* px = s->px.data();
  const double* py = s->py.data();
  const double* pz = s->pz.data();
  const double* nx = s->nx.data();
  const double* ny = s->ny.data();
  const double* nz = s->nz.data();
  int* b0 = s->b0.data();
  int* b1 = s->b1.data();
  int* b2 = s->b2.data();
  int* exact = s->exact.data();
#pragma omp simd
  for (int j = 0; j < m; ++j) {
    const double dx = px[j] - p1x, dy = py[j] - p1y, dz = pz[j] - p1z;
    const double len = std::sqrt(dx * dx + dy * dy + dz * dz);
    const bool zero_len = len == 0.0;
    const double sl = zero_len ? 1.0 : len;
    const double n2x = nx[j], n2y = ny[j], n2z = nz[j];
    const double a1 = (n1x * dx + n1y * dy + n1z * dz) / sl;
    const double a2 = (n2x * dx + n2y * dy + n2z * dz) / sl;
    const double x1 = std::fabs(a1), x2 = std::fabs(a2);
    const bool lt = x1 < x2;
    const bool sw = lt && x2 - x1 > 1e-13 * x2 && x2 > 1e-15 && x1 < 1 - 1e-12;
    const bool undecided = lt && !sw;
    const double ux = sw ? n2x : n1x, uy = sw ? n2y : n1y, uz = sw ? n2z : n1z;
    const double tx = sw ? n1x : n2x, ty = sw ? n1y : n2y, tz = sw ? n1z : n2z;
    const double ex = sw ? -dx : dx, ey = sw ? -dy : dy, ez = sw ? -dz : dz;
    const double phi = sw ? -a2 : a1;
    double vx = ey * uz - ez * uy, vy = ez * ux - ex * uz, vz = ex * uy - ey * ux;
    const double vn = std::sqrt(vx * vx + vy * vy + vz * vz);
    const bool zero_v = vn == 0.0;
    const double svn = zero_v ? 1.0 : vn;
    vx = vx / svn;
    vy = vy / svn;
    vz = vz / svn;
    const double wx = uy * vz - uz * vy, wy = uz * vx - ux * vz, wz = ux * vy - uy * vx;
    const double Y = wx * tx + wy * ty + wz * tz;
    const double X = ux * tx + uy * ty + uz * tz;
    const double alpha = vx * tx + vy * ty + vz * tz;
    // atan2(Y, X) by octant reduction.
    const double ax = std::fabs(X), ay = std::fabs(Y);
    const double mx = ax > ay ? ax : ay, mn = ax > ay ? ay : ax;
    double th = atan01(mn / (mx > 0 ? mx : 1.0));
    th = ay > ax ? kPi / 2 - th : th;
    th = X < 0 ? kPi - th : th;
    th = std::copysign(th, Y);
    const double st = 11 * (th + kPi) / (2.0 * kPi);
    const double fl = std::floor(st);
    const bool edge = st - fl < 1e-7 || fl + 1 - st < 1e-7 || !(mx > 0);
    const bool zero = zero_len || zero_v;
    const double fa = std::floor(11 * (alpha + 1.0) * 0.5);
    const double fp = std::floor(11 * (phi + 1.0) * 0.5);
    const int i0 = static_cast<int>(fl), i1 = static_cast<int>(fa), i2 = static_cast<int>(fp);
    b0[j] = zero ? 5 : (i0 < 0 ? 0 : (i0 > 10 ? 10 : i0));
    b1[j] = zero ? 16 : 11 + (i1 < 0 ? 0 : (i1 > 10 ? 10 : i1));
    b2[j] = zero ? 27 : 22 + (i2 < 0 ? 0 : (i2 > 10 ? 10 : i2));
    exact[j] = undecided || (edge && !zero);
  }
  for (int j = 0; j < m; ++j) {
    if (!exact[j]) continue;
    const size_t q = static_cast<size_t>(idx[j]);
    int b[3];
    feature_bins(pair_features(p, n, cloud.points[q], cloud.normals[q]), b);
    b0[j] = b[0];
    b1[j] = b[1];
    b2[j] = b[2];
  }
}

}  // namespace

Eigen::Vector3d pair_features(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1,
                              const Eigen::Vector3d& p2, const Eigen::Vector3d& n2) {
  Eigen::Vector3d d = p2 - p1;
  const double len = d.norm();
  if (len == 0.0) return Eigen::Vector3d::Zero();
  const double a1 = cosine(n1, d, len);
  const double a2 = cosine(n2, d, len);
  const Eigen::Vector3d* u = &n1;
  const Eigen::Vector3d* t = &n2;
  double phi = a1;
  if (swap_roles(a1, a2)) {
    u = &n2;
    t = &n1;
    d = -d;
    phi = -a2;
  }
  Eigen::Vector3d v = d.cross(*u);
  const double vn = v.norm();
  if (vn == 0.0) return Eigen::Vector3d::Zero();
  v /= vn;
  const Eigen::Vector3d w = u->cross(v);
  return {std::atan2(w.dot(*t), u->dot(*t)), v.dot(*t), phi};
}

Result<FpfhFeatures> compute_fpfh(const PointCloud& cloud, const NeighborLists& nl,
                                  const FpfhParams& params) {
  const size_t n = cloud.points.size();
  if (n == 0)
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: the point cloud is empty");
  if (!cloud.has_normals())
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: the point cloud has no normals");
  if (nl.count.size() != n) {
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: neighbour lists cover " +
                                                       std::to_string(nl.count.size()) +
                                                       " points, cloud has " + std::to_string(n));
  }
  if (!(params.radius > 0) || params.max_nn < 1) {
    return make_error(ErrorCode::kInvalidArgument,
                      "compute_fpfh: radius must be > 0 and max_nn >= 1");
  }
  if (nl.radius < params.radius || (nl.max_nn < params.max_nn && nl.max_nn < static_cast<int>(n))) {
    return make_error(ErrorCode::kInvalidArgument,
                      "compute_fpfh: neighbour lists (radius " + std::to_string(nl.radius) +
                          ", max_nn " + std::to_string(nl.max_nn) +
                          ") are smaller than the requested neighbourhood");
  }
  std::vector<double> spfh(n * kFpfhBins, 0.0);
  parallel_for(
      static_cast<int64_t>(n),
      [&](int64_t b, int64_t e) {
        NeighborScratch scratch;
        PairScratch ps;
        for (size_t i = static_cast<size_t>(b); i < static_cast<size_t>(e); ++i) {
          const NeighborView nv = select_neighbors(nl, i, params.radius, params.max_nn, &scratch);
          const int k = nv.count;
          if (k <= 1) continue;
          const double incr = 100.0 / static_cast<double>(k - 1);
          double* h = &spfh[i * kFpfhBins];
          pair_bins(cloud, cloud.points[i], cloud.normals[i], nv.index + 1, k - 1, &ps);
          for (int j = 0; j < k - 1; ++j) {
            h[ps.b0[static_cast<size_t>(j)]] += incr;
            h[ps.b1[static_cast<size_t>(j)]] += incr;
            h[ps.b2[static_cast<size_t>(j)]] += incr;
          }
        }
      },
      64);

  FpfhFeatures out;
  out.num_points = static_cast<int64_t>(n);
  out.values.assign(n * kFpfhBins, 0.0);
  parallel_for(
      static_cast<int64_t>(n),
      [&](int64_t b, int64_t e) {
        NeighborScratch scratch;
        for (size_t i = static_cast<size_t>(b); i < static_cast<size_t>(e); ++i) {
          const NeighborView nv = select_neighbors(nl, i, params.radius, params.max_nn, &scratch);
          const int k = nv.count;
          if (k <= 1) continue;
          double* f = &out.values[i * kFpfhBins];
          const int* idx = nv.index;
          const double* d2 = nv.dist2;
          for (int j = 1; j < k; ++j) {
            if (d2[j] == 0.0) continue;
            const double inv = 1.0 / d2[j];
            const double* s = &spfh[static_cast<size_t>(idx[j]) * kFpfhBins];
#pragma omp simd
            for (int c = 0; c < kFpfhBins; ++c) f[c] += s[c] * inv;
          }
          // Block sums after the accumulation (Open3D sums as it goes; the
          // difference is rounding, ~1e-16 relative).
          double sum[3];
          for (int blk = 0; blk < 3; ++blk) {
            double t = 0;
            for (int c = 0; c < 11; ++c) t += f[blk * 11 + c];
            sum[blk] = t != 0.0 ? 100.0 / t : 0.0;
          }
          const double* own = &spfh[i * kFpfhBins];
          for (int c = 0; c < kFpfhBins; ++c) f[c] = f[c] * sum[c / 11] + own[c];
        }
      },
      64);
  return out;
}

Result<FpfhFeatures> compute_fpfh(const PointCloud& cloud, const FpfhParams& params) {
  if (cloud.points.empty())
    return make_error(ErrorCode::kInvalidArgument, "compute_fpfh: the point cloud is empty");
  const KdTree3 tree = build_tree(cloud.points);
  const NeighborLists nl = search_hybrid_self(tree, params.radius, params.max_nn);
  return compute_fpfh(cloud, nl, params);
}

}  // namespace grasprt::registration
