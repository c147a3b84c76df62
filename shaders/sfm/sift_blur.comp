#version 460
// One pass of a separable Gaussian blur, edges replicated (VLFeat's padding
// by continuity). The half-width W and the taps are specialization constants,
// so the loops unroll into constant multiplies (on lavapipe a tap read from
// memory costs as much as the pixel). Each invocation computes
// PX_SIFT_BLUR_RUN consecutive outputs along the pass from RUN + 2W loads (a
// register-blocked sliding window), summing j = -W..W in the CPU's order.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "sfm/sfm_interface.h"

layout(local_size_x = PX_SIFT_WG_X, local_size_y = PX_SIFT_WG_Y) in;
layout(constant_id = PX_SPEC_SIFT_RADIUS) const int W = 1;
layout(constant_id = PX_SPEC_SIFT_DIR) const uint DIR = 0;
#define TAP(i) layout(constant_id = PX_SPEC_SIFT_TAP0 + i) const float T##i = 0.0;
TAP(0) TAP(1) TAP(2) TAP(3) TAP(4) TAP(5) TAP(6) TAP(7)
TAP(8) TAP(9) TAP(10) TAP(11) TAP(12) TAP(13) TAP(14) TAP(15)
TAP(16) TAP(17) TAP(18) TAP(19) TAP(20) TAP(21) TAP(22) TAP(23)
TAP(24) TAP(25) TAP(26) TAP(27) TAP(28) TAP(29) TAP(30) TAP(31)
TAP(32) TAP(33) TAP(34) TAP(35) TAP(36) TAP(37) TAP(38) TAP(39)
TAP(40) TAP(41) TAP(42) TAP(43) TAP(44) TAP(45) TAP(46) TAP(47)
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
  PxF32 src = PxF32(pc.src), dst = PxF32(pc.dst);
  // Indexed by constants once the loops unroll, so no memory behind it.
  const float taps[PX_SIFT_MAX_RADIUS + 1] = float[](
      T0, T1, T2, T3, T4, T5, T6, T7, T8, T9, T10, T11,
      T12, T13, T14, T15, T16, T17, T18, T19, T20, T21, T22, T23,
      T24, T25, T26, T27, T28, T29, T30, T31, T32, T33, T34, T35,
      T36, T37, T38, T39, T40, T41, T42, T43, T44, T45, T46, T47);
  float acc[RUN];
  [[unroll]] for (int i = 0; i < RUN; ++i) acc[i] = 0.0;
  [[unroll]] for (int t = 0; t < RUN + 2 * W; ++t) {
    float u = src.v[base + clamp(i0 - W + t, 0, n - 1) * step];
    [[unroll]] for (int i = 0; i < RUN; ++i) {
      int j = t - i;
      if (j >= 0 && j <= 2 * W) acc[i] += taps[abs(j - W)] * u;
    }
  }
  [[unroll]] for (int i = 0; i < RUN; ++i)
    if (i0 + i < n) dst.v[base + (i0 + i) * step] = acc[i];
}
