#!/usr/bin/python3
"""Open3D side of the TSDF steps of `parallax bench points`: the frames that
bench/points_bench.cpp wrote to DIR (meta.json, depth_I.f32, color_I.f32)
fused with Open3D's ScalableTSDFVolume (its default 16^3 units) and meshed.
Prints one JSON object: step -> {ms, ...}."""
import json
import sys

import numpy as np
import open3d as o3d

from peer_timing import best_ms

d, reps = sys.argv[1], int(sys.argv[2])
m = json.load(open(f"{d}/meta.json"))
W, H = m["width"], m["height"]
K = o3d.camera.PinholeCameraIntrinsic(W, H, m["fx"], m["fy"], m["cx"], m["cy"])
frames = []
for i, T in enumerate(m["frames"]):
    depth = np.fromfile(f"{d}/depth_{i}.f32", dtype=np.float32).reshape(H, W)
    color = (np.fromfile(f"{d}/color_{i}.f32", dtype=np.float32).reshape(H, W, 3) * 255 + 0.5).astype(np.uint8)
    frames.append((depth, color, np.linalg.inv(np.array(T))))


def fuse():
    v = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=m["voxel"], sdf_trunc=m["trunc"], color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8)
    for depth, color, ext in frames:
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(color), o3d.geometry.Image(depth), depth_scale=1.0, depth_trunc=m["max_depth"],
            convert_rgb_to_intensity=False)
        v.integrate(rgbd, K, ext)
    return v


ms, vol = best_ms(fuse, reps)
mms, mesh = best_ms(vol.extract_triangle_mesh, reps)
print(json.dumps({"tsdf": {"ms": ms, "frames": len(frames)}, "tsdf_mesh": {"ms": mms, "triangles": len(mesh.triangles)}}))
