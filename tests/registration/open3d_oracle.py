"""Open3D 0.16 oracle for the registration tests (test time only).

Usage (run with /usr/bin/python3, Debian's python3-open3d):
  open3d_oracle.py fpfh CLOUD.npy RADIUS MAX_NN OUT.npy
      CLOUD.npy is N x 6 float64 (x y z nx ny nz); writes Open3D's FPFH as
      N x 33 float64 (rows = points).
  open3d_oracle.py register SRC.npy TGT.npy VOXEL ICP_DIST SEED OURS.npy OUT.json
      SRC/TGT are N x 3 float64 clouds used as given (already down-sampled).
      Runs the Open3D tutorial pipeline on them: normals Hybrid(2v, 30),
      FPFH Hybrid(5v, 100), RANSAC on feature matching (mutual filter,
      distance 1.5v, ransac_n 3, EdgeLength(0.9) + Distance(1.5v),
      criteria (100000, 0.999)), then point-to-plane ICP at ICP_DIST.
      OURS.npy is our 4x4 transform; both transforms are scored with
      Open3D's evaluate_registration at ICP_DIST. Writes JSON.
      Open3D's RANSAC is parallel and not deterministic even with a seed
      (seen here: 0.946 and 0.953 final fitness on the same clouds in two
      runs: the gripper's two half-turn-symmetric basins), so the pipeline
      runs RUNS = 5 times and the best run (higher fitness, then lower RMSE,
      as Open3D ranks results) is reported, with every run's fitness beside
      it.
"""
import json
import sys

import numpy as np
import open3d as o3d

reg = o3d.pipelines.registration
RUNS = 5


def cloud(points, normals=None):
    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(points)
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(normals)
    return pc


def fpfh(args):
    data = np.load(args[0])
    pc = cloud(data[:, :3], data[:, 3:6])
    f = reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=float(args[1]), max_nn=int(args[2])))
    np.save(args[3], np.asarray(f.data).T.copy())


def register(args):
    src = cloud(np.load(args[0]))
    tgt = cloud(np.load(args[1]))
    v, icp_dist, seed = float(args[2]), float(args[3]), int(args[4])
    ours = np.load(args[5])
    o3d.utility.random.seed(seed)
    feats = []
    for pc in (src, tgt):
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
        feats.append(reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100)))
    d = 1.5 * v
    runs = []
    for _ in range(RUNS):
        ransac = reg.registration_ransac_based_on_feature_matching(
            src, tgt, feats[0], feats[1], True, d, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(d)],
            reg.RANSACConvergenceCriteria(100000, 0.999))
        icp = reg.registration_icp(src, tgt, icp_dist, ransac.transformation, reg.TransformationEstimationPointToPlane())
        runs.append((icp.fitness, ransac, icp))
    runs.sort(key=lambda r: (-r[0], r[2].inlier_rmse))
    _, ransac, icp = runs[0]
    mine = reg.evaluate_registration(src, tgt, icp_dist, ours)
    out = {
        "open3d_ransac_fitness": ransac.fitness,
        "open3d_fitness": icp.fitness,
        "open3d_inlier_rmse": icp.inlier_rmse,
        "open3d_fitness_runs": [r[0] for r in runs],
        "ours_fitness": mine.fitness,
        "ours_inlier_rmse": mine.inlier_rmse,
        "open3d_transform": np.asarray(icp.transformation).tolist(),
    }
    with open(args[6], "w") as fh:
        json.dump(out, fh)


if __name__ == "__main__":
    {"fpfh": fpfh, "register": register}[sys.argv[1]](sys.argv[2:])
