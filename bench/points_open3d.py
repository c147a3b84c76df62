#!/usr/bin/python3
"""Open3D side of `parallax bench points`: the lidar-pair pipeline with the
issue's settings (0.25 m voxels, hybrid normals r=1.0/20, ICP max distance
1.0 m, FPFH r=1.25/100, RANSAC after a 60 deg / 5.8 m perturbation).
Prints one JSON object: step -> {ms, rot_deg, trans_m, points}."""
import json
import sys

import numpy as np
import open3d as o3d

from peer_timing import best_ms

reg = o3d.pipelines.registration


def err(T, gt):
    d = np.linalg.inv(gt) @ T
    c = np.clip((np.trace(d[:3, :3]) - 1) / 2, -1, 1)
    return float(np.degrees(np.arccos(c))), float(np.linalg.norm(T[:3, 3] - gt[:3, 3]))


def perturbation():
    a = np.radians(60.0)
    axis = np.array([0.3, 0.2, 1.0])
    axis /= np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    P = np.eye(4)
    P[:3, :3] = np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K
    P[:3, 3] = np.array([4.0, -3.0, 2.5]) * 5.8 / np.linalg.norm([4.0, -3.0, 2.5])
    return P


def main():
    d = sys.argv[1]
    reps = int(sys.argv[2]) if len(sys.argv) > 2 else 5
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    src = o3d.io.read_point_cloud(d + "/source.ply")
    tgt = o3d.io.read_point_cloud(d + "/target.ply")
    gt = np.loadtxt(d + "/T_target_source.txt")
    r = {}
    ms, s = best_ms(lambda: src.voxel_down_sample(0.25), 4 * reps)
    t = tgt.voxel_down_sample(0.25)
    r["voxel"] = {"ms": ms, "points": len(s.points)}
    hyb = o3d.geometry.KDTreeSearchParamHybrid(1.0, 20)
    ms, _ = best_ms(lambda: s.estimate_normals(hyb), 4 * reps)
    t.estimate_normals(hyb)
    r["normals"] = {"ms": ms}
    crit = reg.ICPConvergenceCriteria(max_iteration=30)
    I = np.eye(4)
    for name, est in [("icp", reg.TransformationEstimationPointToPoint()),
                      ("p2plane", reg.TransformationEstimationPointToPlane())]:
        ms, res = best_ms(lambda: reg.registration_icp(s, t, 1.0, I, est, crit), reps)
        a, b = err(res.transformation, gt)
        r[name] = {"ms": ms, "rot_deg": a, "trans_m": b, "fitness": res.fitness, "inlier_rmse": res.inlier_rmse}
    ms, res = best_ms(lambda: reg.registration_generalized_icp(
        s, t, 1.0, I, reg.TransformationEstimationForGeneralizedICP(), crit), reps)
    a, b = err(res.transformation, gt)
    r["gicp"] = {"ms": ms, "rot_deg": a, "trans_m": b, "fitness": res.fitness, "inlier_rmse": res.inlier_rmse}
    fp = o3d.geometry.KDTreeSearchParamHybrid(1.25, 100)
    ms, fs = best_ms(lambda: reg.compute_fpfh_feature(s, fp), reps)
    ft = reg.compute_fpfh_feature(t, fp)
    r["fpfh"] = {"ms": ms}
    P = perturbation()
    sp = o3d.geometry.PointCloud(s)
    sp.transform(P)
    checkers = [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(0.75)]
    ms, res = best_ms(lambda: reg.registration_ransac_based_on_feature_matching(
        sp, t, fs, ft, True, 0.75, reg.TransformationEstimationPointToPoint(False), 3, checkers,
        reg.RANSACConvergenceCriteria(100000, 0.999)), max(1, reps // 2))
    a, b = err(res.transformation @ P, gt)
    r["ransac"] = {"ms": ms, "rot_deg": a, "trans_m": b, "fitness": res.fitness}
    print(json.dumps(r))


if __name__ == "__main__":
    main()
