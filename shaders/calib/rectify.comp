#version 460
// Undistort-rectify remap (as cv::initUndistortRectifyMap + cv::remap, bilinear),
// CPU reference: calib::rectify_map + calib::remap_bilinear.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "calib/calib_interface.h"

layout(local_size_x = PX_RECTIFY_WG_X, local_size_y = PX_RECTIFY_WG_Y) in;
layout(push_constant) uniform Push { RectifyPush pc; };

void main() {
  uvec2 id = gl_GlobalInvocationID.xy;
  if (id.x >= pc.dst_w || id.y >= pc.dst_h) return;
  PxF32 prm = PxF32(pc.params);
  float fx = prm.v[PX_RECTIFY_P], fy = prm.v[PX_RECTIFY_P + 1], cx = prm.v[PX_RECTIFY_P + 2], cy = prm.v[PX_RECTIFY_P + 3];
  vec3 q = vec3((float(id.x) - cx) / fx, (float(id.y) - cy) / fy, 1.0);
  vec3 X;
  for (int r = 0; r < 3; ++r)
    X[r] = prm.v[PX_RECTIFY_RINV + 3 * r] * q.x + prm.v[PX_RECTIFY_RINV + 3 * r + 1] * q.y + prm.v[PX_RECTIFY_RINV + 3 * r + 2] * q.z;
  float outv = pc.border;
  if (X.z > 0.0) {
    float x = X.x / X.z, y = X.y / X.z;
    float k1 = prm.v[PX_RECTIFY_DIST], k2 = prm.v[PX_RECTIFY_DIST + 1], p1 = prm.v[PX_RECTIFY_DIST + 2],
          p2 = prm.v[PX_RECTIFY_DIST + 3], k3 = prm.v[PX_RECTIFY_DIST + 4], k4 = prm.v[PX_RECTIFY_DIST + 5],
          k5 = prm.v[PX_RECTIFY_DIST + 6], k6 = prm.v[PX_RECTIFY_DIST + 7];
    float r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
    float rad = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
    float xd = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x);
    float yd = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y;
    float sx = prm.v[PX_RECTIFY_K] * xd + prm.v[PX_RECTIFY_K + 2];
    float sy = prm.v[PX_RECTIFY_K + 1] * yd + prm.v[PX_RECTIFY_K + 3];
    float W = float(pc.src_w), H = float(pc.src_h);
    if (sx >= 0.0 && sy >= 0.0 && sx <= W - 1.0 && sy <= H - 1.0) {
      uint x0 = min(uint(sx), max(pc.src_w, 2u) - 2u), y0 = min(uint(sy), max(pc.src_h, 2u) - 2u);
      uint x1 = min(x0 + 1u, pc.src_w - 1u), y1 = min(y0 + 1u, pc.src_h - 1u);
      float ax = sx - float(x0), ay = sy - float(y0);
      PxF32 src = PxF32(pc.src);
      float a = src.v[y0 * pc.src_w + x0], b = src.v[y0 * pc.src_w + x1];
      float c = src.v[y1 * pc.src_w + x0], d = src.v[y1 * pc.src_w + x1];
      outv = (1.0 - ay) * ((1.0 - ax) * a + ax * b) + ay * ((1.0 - ax) * c + ax * d);
    }
  }
  PxF32(pc.dst).v[id.y * pc.dst_w + id.x] = outv;
}
