#include "models/registration/ransac.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "engine/rng.hpp"
#include "engine/threads.hpp"
#include "models/registration/feature_match.hpp"
#include "models/registration/kd_tree.hpp"
#include "models/registration/rigid_transform.hpp"

namespace grasprt::registration {
namespace {

struct Hypothesis {
  bool valid = false;
  RegistrationResult result;
};

// Scores T like evaluate_registration, but stops (returning false) once the
// match count cannot reach `need` any more.
bool score_bounded(const PointCloud& source, const KdTree3& tree, double max_dist,
                   const Eigen::Matrix4d& T, int64_t need, RegistrationResult* out) {
  const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = T.topRightCorner<3, 1>();
  const double max_d2 = max_dist * max_dist;
  const int64_t n = static_cast<int64_t>(source.size());
  int64_t matches = 0;
  double err = 0;
  for (int64_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = R * source.points[static_cast<size_t>(i)] + t;
    double d2;
    if (tree.nearest(p.data(), max_d2, &d2) >= 0) {
      ++matches;
      err += d2;
    } else if (matches + (n - i - 1) < need) {
      return false;
    }
  }
  out->transform = T;
  out->num_inliers = matches;
  out->fitness = static_cast<double>(matches) / static_cast<double>(n);
  out->inlier_rmse = matches > 0 ? std::sqrt(err / static_cast<double>(matches)) : 0.0;
  return true;
}

}  // namespace

Correspondences feature_correspondences(const FpfhFeatures& source, const FpfhFeatures& target,
                                        bool mutual_filter, int ransac_n) {
  std::vector<int> s2t, t2s;
  nearest_features(source, target, &s2t, mutual_filter ? &t2s : nullptr);
  Correspondences all;
  all.reserve(static_cast<size_t>(source.num_points));
  for (int64_t i = 0; i < source.num_points; ++i)
    all.emplace_back(static_cast<int>(i), s2t[static_cast<size_t>(i)]);
  if (!mutual_filter) return all;
  Correspondences mutual;
  for (const auto& [i, j] : all) {
    if (j >= 0 && t2s[static_cast<size_t>(j)] == i) mutual.emplace_back(i, j);
  }
  return static_cast<int>(mutual.size()) >= 3 * ransac_n ? mutual : all;
}

Result<RegistrationResult> ransac_registration(const PointCloud& source, const PointCloud& target,
                                               const KdTree3& target_tree,
                                               const FpfhFeatures& source_features,
                                               const FpfhFeatures& target_features,
                                               const RansacParams& p) {
  if (source.empty() || target.empty()) {
    return make_error(ErrorCode::kInvalidArgument, std::string("ransac_registration: the ") +
                                                       (source.empty() ? "source" : "target") +
                                                       " cloud is empty");
  }
  if (source_features.num_points != static_cast<int64_t>(source.size()) ||
      target_features.num_points != static_cast<int64_t>(target.size()) ||
      target_tree.size() != static_cast<int>(target.size())) {
    return make_error(ErrorCode::kInvalidArgument,
                      "ransac_registration: features/tree do not match the clouds (" +
                          std::to_string(source_features.num_points) + " source features for " +
                          std::to_string(source.size()) + " points, " +
                          std::to_string(target_features.num_points) + " target features for " +
                          std::to_string(target.size()) + " points)");
  }
  if (p.ransac_n < 3 || !(p.max_correspondence_distance > 0) || p.max_iteration < 1 ||
      !(p.confidence > 0) || p.confidence > 1 || p.edge_length_ratio < 0 ||
      p.edge_length_ratio >= 1) {
    return make_error(ErrorCode::kInvalidArgument,
                      "ransac_registration: need ransac_n >= 3, max_correspondence_distance > 0, "
                      "max_iteration >= 1, "
                      "confidence in (0, 1] and edge_length_ratio in [0, 1)");
  }
  const Correspondences corres =
      feature_correspondences(source_features, target_features, p.mutual_filter, p.ransac_n);
  const int nc = static_cast<int>(corres.size());
  if (nc < p.ransac_n) {
    return make_error(ErrorCode::kNoConvergence, "RANSAC: only " + std::to_string(nc) +
                                                     " feature correspondences, need at least " +
                                                     std::to_string(p.ransac_n));
  }

  const int n = p.ransac_n;
  const double tau = p.max_correspondence_distance;
  // Batch sizes are fixed (independent of the thread count), so results are identical for any
  // thread count. They start small and double: the first good hypothesis then bounds (and
  // cuts short) the validations of the next batches sooner, and the early exit, often after a
  // few dozen iterations, wastes less of a batch.
  constexpr int kFirstBatch = 16, kMaxBatch = 256;
  int batch_size = kFirstBatch;
  std::vector<Hypothesis> batch(kMaxBatch);
  // Small clouds validate a batch in about a millisecond: one thread (the
  // result is the same either way).
  const int64_t grain = source.size() >= 4096 ? 1 : kMaxBatch;
  RegistrationResult best;
  bool have_best = false;
  int64_t est_k = p.max_iteration;
  int64_t validations = 0;
  int64_t it = 0;
  bool stop = false;
  while (!stop && it < p.max_iteration && it < est_k) {
    const int64_t count = std::min<int64_t>(batch_size, p.max_iteration - it);
    batch_size = std::min(kMaxBatch, 2 * batch_size);
    const int64_t need =
        have_best ? best.num_inliers : 0;  // match count that could still beat the best
    parallel_for(
        count,
        [&](int64_t b, int64_t e) {
          std::vector<Eigen::Vector3d> s(static_cast<size_t>(n)), t(static_cast<size_t>(n));
          for (int64_t k = b; k < e; ++k) {
            Hypothesis& h = batch[static_cast<size_t>(k)];
            h.valid = false;
            Philox rng(p.seed, static_cast<uint64_t>(it + k));
            for (int j = 0; j < n; ++j) {
              const auto& c = corres[rng.below(static_cast<uint32_t>(nc))];
              s[static_cast<size_t>(j)] = source.points[static_cast<size_t>(c.first)];
              t[static_cast<size_t>(j)] = target.points[static_cast<size_t>(c.second)];
            }
            bool ok = true;
            if (p.edge_length_ratio > 0) {
              for (int a = 0; a < n && ok; ++a) {
                for (int c = a + 1; c < n && ok; ++c) {
                  const double ds = (s[static_cast<size_t>(a)] - s[static_cast<size_t>(c)]).norm();
                  const double dt = (t[static_cast<size_t>(a)] - t[static_cast<size_t>(c)]).norm();
                  ok = !(ds < dt * p.edge_length_ratio || dt < ds * p.edge_length_ratio);
                }
              }
            }
            if (!ok) continue;
            Eigen::Matrix4d T;
            if (!kabsch(s.data(), t.data(), n, &T)) continue;
            if (p.distance_check) {
              const Eigen::Matrix3d R = T.topLeftCorner<3, 3>();
              const Eigen::Vector3d tr = T.topRightCorner<3, 1>();
              for (int j = 0; j < n && ok; ++j) {
                ok = (R * s[static_cast<size_t>(j)] + tr - t[static_cast<size_t>(j)]).norm() <= tau;
              }
              if (!ok) continue;
            }
            h.valid = true;
            // fitness -1 marks a hypothesis abandoned because it cannot beat the best.
            if (!score_bounded(source, target_tree, tau, T, need, &h.result)) h.result.fitness = -1;
          }
        },
        grain);
    // Accept in iteration order, exactly as the serial loop would.
    for (int64_t k = 0; k < count; ++k, ++it) {
      if (it >= est_k) {
        stop = true;
        break;
      }
      const Hypothesis& h = batch[static_cast<size_t>(k)];
      if (!h.valid) continue;
      ++validations;
      if (h.result.fitness < 0) continue;  // could not beat an earlier best
      if (have_best && !h.result.better_than(best)) continue;
      best = h.result;
      have_best = true;
      // Inlier ratio among the putative correspondences.
      const Eigen::Matrix3d R = best.transform.topLeftCorner<3, 3>();
      const Eigen::Vector3d tr = best.transform.topRightCorner<3, 1>();
      int64_t inl = 0;
      for (const auto& [i, j] : corres) {
        if ((R * source.points[static_cast<size_t>(i)] + tr - target.points[static_cast<size_t>(j)])
                .squaredNorm() < tau * tau)
          ++inl;
      }
      const double w = static_cast<double>(inl) / nc;
      if (w <= 0.0 || p.confidence >= 1.0) continue;
      const double k_est =
          w >= 1.0 ? 0.0 : std::log(1.0 - p.confidence) / std::log(1.0 - std::pow(w, n));
      if (k_est < static_cast<double>(est_k)) est_k = static_cast<int64_t>(std::ceil(k_est));
    }
  }
  if (!have_best) {
    return make_error(ErrorCode::kNoConvergence,
                      "RANSAC: none of " + std::to_string(it) + " hypotheses from " +
                          std::to_string(nc) +
                          " feature correspondences passed the edge-length and distance "
                          "checks");
  }
  best.iterations = static_cast<int>(it);
  best.validations = validations;
  best.converged = true;
  return best;
}

}  // namespace grasprt::registration
