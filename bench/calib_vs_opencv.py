#!/usr/bin/python3
"""Calibration on ../shared/data/stereo/calib-chessboard: ours (parallax calib
stereo --json) against OpenCV (python3-opencv, the peer) in the same run.

usage: bench/calib_vs_opencv.py PARALLAX_BINARY [DATA_DIR]
Prints detections, mono and stereo RMS, rectified row error and wall time for
both, with ratios. OpenCV runs findChessboardCorners + cornerSubPix(11x11),
calibrateCamera, stereoCalibrate and stereoRectify (alpha -1), the usual recipe.
"""
import glob, json, os, subprocess, sys, time

import cv2
import numpy as np

exe = sys.argv[1]
data = sys.argv[2] if len(sys.argv) > 2 else os.path.join(os.path.dirname(__file__), "../../shared/data/stereo/calib-chessboard")
L = sorted(glob.glob(os.path.join(data, "left*.jpg")))
R = sorted(glob.glob(os.path.join(data, "right*.jpg")))
board = (9, 6)
obj = np.zeros((54, 3), np.float32)
obj[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2)

t0 = time.time()
crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.001)
ol, il, ir, size = [], [], [], None
for a, b in zip(L, R):
    ga, gb = cv2.imread(a, 0), cv2.imread(b, 0)
    size = ga.shape[::-1]
    fa, ca = cv2.findChessboardCorners(ga, board)
    fb, cb = cv2.findChessboardCorners(gb, board)
    if fa and fb:
        ol.append(obj)
        il.append(cv2.cornerSubPix(ga, ca, (5, 5), (-1, -1), crit))
        ir.append(cv2.cornerSubPix(gb, cb, (5, 5), (-1, -1), crit))
rl, K1, D1, _, _ = cv2.calibrateCamera(ol, il, size, None, None)
rr, K2, D2, _, _ = cv2.calibrateCamera(ol, ir, size, None, None)
cv = {"pairs": len(ol), "mono_left": rl, "mono_right": rr}
for name, flags in (("fix", cv2.CALIB_FIX_INTRINSIC), ("joint", cv2.CALIB_USE_INTRINSIC_GUESS)):
    rs, k1, d1, k2, d2, Rm, T, E, F = cv2.stereoCalibrate(ol, il, ir, K1.copy(), D1.copy(), K2.copy(), D2.copy(), size,
                                                          flags=flags, criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 100, 1e-6))
    R1, R2, P1, P2, Q, roi1, roi2 = cv2.stereoRectify(k1, d1, k2, d2, size, Rm, T, alpha=-1)
    dy = []
    for a, b in zip(il, ir):
        pa = cv2.undistortPoints(a, k1, d1, R=R1, P=P1).reshape(-1, 2)
        pb = cv2.undistortPoints(b, k2, d2, R=R2, P=P2).reshape(-1, 2)
        dy.append(np.abs(pa[:, 1] - pb[:, 1]))
    cv["stereo_" + name] = rs
    cv["dy_" + name] = float(np.mean(np.concatenate(dy)))
cv["seconds"] = time.time() - t0

ours = {}
for name, extra in (("fix", ["--fix-intrinsics"]), ("joint", [])):
    t0 = time.time()
    out = subprocess.run([exe, "-q", "calib", "stereo", "--left", os.path.join(data, "left*.jpg"), "--right",
                          os.path.join(data, "right*.jpg"), "--board", "9x6", "--out", "/tmp/px-bench-calib.json",
                          "--json"] + extra, check=True, capture_output=True, text=True).stdout
    j = json.loads(out)
    ours.update({"pairs": len(j["views"]), "mono_left": j["rms_left_mono"], "mono_right": j["rms_right_mono"],
                 "stereo_" + name: j["rms"], "dy_" + name: j["rectified_row_error"], "seconds_" + name: time.time() - t0})
ours["seconds"] = ours["seconds_joint"]

rows = [("pairs found (of %d)" % len(L), "pairs"), ("mono RMS left, px", "mono_left"), ("mono RMS right, px", "mono_right"),
        ("stereo RMS, intrinsics fixed, px", "stereo_fix"), ("stereo RMS, joint, px", "stereo_joint"),
        ("rectified mean abs dy, fixed, px", "dy_fix"), ("rectified mean abs dy, joint, px", "dy_joint"), ("wall time (joint), s", "seconds")]
print("| measure | parallax | OpenCV %s | ours / OpenCV |" % cv2.__version__)
print("|---|---|---|---|")
for label, k in rows:
    a, b = ours[k], cv[k]
    fmt = "%d" if isinstance(a, int) else "%.4f"
    print("| %s | %s | %s | %.3f |" % (label, fmt % a, fmt % b, a / b))
