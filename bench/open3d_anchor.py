"""Open3D 0.16 anchor for bench_registration (run pinned: taskset -c 0,1).

Usage: /usr/bin/python3 bench/open3d_anchor.py SRC.npy TGT.npy VOXEL ICP_DIST REPS
SRC/TGT: N x 3 float64 clouds, used as given (no down-sampling). Times the
tutorial pipeline with the same parameters as bench_registration: normals
Hybrid(2v, 30), FPFH Hybrid(5v, 100), RANSAC on feature matching (mutual
filter, 1.5v, ransac_n 3, EdgeLength(0.9) + Distance(1.5v), (100000,
0.999)), point-to-plane ICP at ICP_DIST (60 iterations, 1e-6 / 1e-8, the
same criteria as ours). Prints one JSON line of median seconds per step
over REPS runs (after one warm-up when REPS > 1), the median process CPU seconds
(cpu_total, both threads; a fair comparison when the machine is shared) and
the last run's fitness / RMSE.
"""
import json
import statistics
import sys
import time

import numpy as np
import open3d as o3d

reg = o3d.pipelines.registration


def run(src_pts, tgt_pts, v, icp_dist):
    t = {}
    src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src_pts))
    tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt_pts))
    c0 = time.process_time()
    t0 = time.perf_counter()
    for pc in (src, tgt):
        pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
    t1 = time.perf_counter()
    fs = [reg.compute_fpfh_feature(pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100)) for pc in (src, tgt)]
    t2 = time.perf_counter()
    d = 1.5 * v
    r = reg.registration_ransac_based_on_feature_matching(
        src, tgt, fs[0], fs[1], True, d, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(d)],
        reg.RANSACConvergenceCriteria(100000, 0.999))
    t3 = time.perf_counter()
    icp = reg.registration_icp(src, tgt, icp_dist, r.transformation, reg.TransformationEstimationPointToPlane(),
                               reg.ICPConvergenceCriteria(1e-6, 1e-8, 60))
    t4 = time.perf_counter()
    t.update(normals=t1 - t0, fpfh=t2 - t1, ransac=t3 - t2, icp=t4 - t3, total=t4 - t0,
             cpu_total=time.process_time() - c0)
    return t, icp


def main():
    src, tgt = np.load(sys.argv[1]), np.load(sys.argv[2])
    v, icp_dist, reps = float(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
    o3d.utility.random.seed(0)
    if reps > 1:
        run(src, tgt, v, icp_dist)  # warm-up (skipped for single runs: 50k takes minutes)
    runs = [run(src, tgt, v, icp_dist) for _ in range(reps)]
    out = {k: statistics.median(r[0][k] for r in runs) for k in runs[0][0]}
    out["fitness"] = runs[-1][1].fitness
    out["inlier_rmse"] = runs[-1][1].inlier_rmse
    print(json.dumps(out))


if __name__ == "__main__":
    main()
