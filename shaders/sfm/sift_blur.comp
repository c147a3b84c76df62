#version 460
// One pass of a separable Gaussian blur, edges replicated (VLFeat's padding
// by continuity). Each invocation computes PX_SIFT_BLUR_RUN consecutive
// outputs along the pass from RUN + 2W loads (a register-blocked sliding
// window), with the taps summed in the order j = -W..W like the CPU reference.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "sfm/sfm_interface.h"

layout(local_size_x = PX_SIFT_WG_X, local_size_y = PX_SIFT_WG_Y) in;
layout(constant_id = PX_SPEC_SIFT_RADIUS) const int W = 4;
layout(constant_id = PX_SPEC_SIFT_DIR) const uint DIR = 0;
layout(push_constant) uniform Push { SiftBlurPush pc; };

const int RUN = PX_SIFT_BLUR_RUN;

void main() {
  int w = int(pc.width), h = int(pc.height);
  int a = int(gl_GlobalInvocationID.x), b = int(gl_GlobalInvocationID.y);
  // The run starts at i0 along the pass; `base` and `step` walk it in memory.
  int i0, n, base, step;
  if (DIR == 0u) {
    i0 = a * RUN, n = w, base = b * w, step = 1;
    if (i0 >= w || b >= h) return;
  } else {
    i0 = b * RUN, n = h, base = a, step = w;
    if (i0 >= h || a >= w) return;
  }
  PxF32 src = PxF32(pc.src), taps = PxF32(pc.taps), dst = PxF32(pc.dst);
  float acc[RUN];
  for (int i = 0; i < RUN; ++i) acc[i] = 0.0;
  for (int t = 0; t < RUN + 2 * W; ++t) {
    float u = src.v[base + clamp(i0 - W + t, 0, n - 1) * step];
    for (int i = 0; i < RUN; ++i) {
      int j = t - i;
      if (j >= 0 && j <= 2 * W) acc[i] += taps.v[abs(j - W)] * u;
    }
  }
  for (int i = 0; i < RUN && i0 + i < n; ++i) dst.v[base + (i0 + i) * step] = acc[i];
}
