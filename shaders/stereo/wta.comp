#version 460
// Winner-takes-all over the aggregated costs (or raw costs for BM), one invocation per pixel:
// left disparity with parabolic subpixel refinement and the uniqueness test
// (as OpenCV: invalid when some S(d), |d - best| > 1, has
// S(d) * (100 - ratio) < S(best) * 100), a confidence (S2 - S1) / S2 with S2
// the best cost outside best+-1, and the right view's integer disparity
// (min over d of S(x + d, d)) for the left-right check done after.
// Invalid disparities are NaN.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_WTA_WG) in;
layout(push_constant) uniform Push { StereoWtaPush pc; };
// 0: uint16 SGM sums; 1: the uint8 cost volume itself (block matching).
layout(constant_id = PX_SPEC_STEREO_VOL8) const uint VOL8 = 0;
layout(buffer_reference, std430, buffer_reference_align = 4) buffer PxI32 { int v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxUVec4 { uvec4 v[]; };

const uint BIG = 0xffffffffu;

uint S(PxU32 sum, uint pix, uint k) {
  if (VOL8 != 0u) return (sum.v[(pix * pc.dpad + k) >> 2] >> (8u * (k & 3u))) & 255u;
  uint w = sum.v[(pix * pc.dpad + k) >> 1];
  return (k & 1u) != 0u ? (w >> 16) : (w & 0xffffu);
}

void main() {
  uint pix = px_group_index() * PX_STEREO_WTA_WG + gl_LocalInvocationID.x;
  if (pix >= pc.width * pc.height) return;
  PxU32 sum = PxU32(pc.sum);
  uint D = pc.ndisp;
  uint best = BIG, bi = 0, second = BIG;
  if (VOL8 == 0u) {
    // uint16 sums: 8 disparities per uvec4 load (lavapipe pays per load
    // instruction); Dp is a multiple of 8 and rows are 16-byte aligned.
    PxUVec4 s4 = PxUVec4(pc.sum);
    uint base = (pix * pc.dpad) >> 3;
    for (uint c = 0; c < (D + 7u) / 8u; ++c) {
      uvec4 w = s4.v[base + c];
      [[unroll]] for (uint j = 0; j < 8u; ++j) {
        uint k = c * 8u + j, v = (w[j >> 1] >> (16u * (j & 1u))) & 0xffffu;
        if (k < D && v < best) {
          best = v;
          bi = k;
        }
      }
    }
    for (uint c = 0; c < (D + 7u) / 8u; ++c) {
      uvec4 w = s4.v[base + c];
      [[unroll]] for (uint j = 0; j < 8u; ++j) {
        uint k = c * 8u + j, v = (w[j >> 1] >> (16u * (j & 1u))) & 0xffffu;
        if (k < D && (k + 1u < bi || k > bi + 1u)) second = min(second, v);
      }
    }
  } else {
    for (uint k = 0; k < D; ++k) {
      uint v = S(sum, pix, k);
      if (v < best) {
        best = v;
        bi = k;
      }
    }
    for (uint k = 0; k < D; ++k)
      if (k + 1u < bi || k > bi + 1u) second = min(second, S(sum, pix, k));
  }
  float d = float(int(bi) + pc.min_disp);
  if (pc.subpixel != 0u && bi > 0u && bi + 1u < D) {
    int a = int(S(sum, pix, bi - 1u)), b = int(S(sum, pix, bi + 1u));
    int denom = a + b - 2 * int(best);
    if (denom > 0) d += float(a - b) / float(2 * denom);
  }
  bool unique = pc.uniqueness == 0u || second == BIG ||
                second * (100u - pc.uniqueness) >= best * 100u;
  PxF32(pc.disp).v[pix] = unique ? d : uintBitsToFloat(0x7fc00000u);
  PxF32(pc.conf).v[pix] = second == BIG ? 1.0 : (second == 0u ? 0.0 : float(second - best) / float(second));
  // Right view: pixel xr matches left pixel xr + d.
  uint W = pc.width, xr = pix % W, row = pix - xr;
  uint rbest = BIG;
  int rd = PX_STEREO_NO_DISP;
  for (uint k = 0; k < D; ++k) {
    int xl = int(xr) + pc.min_disp + int(k);
    if (xl < 0 || xl >= int(W)) continue;
    uint v = S(sum, row + uint(xl), k);
    if (v < rbest) {
      rbest = v;
      rd = int(k) + pc.min_disp;
    }
  }
  PxI32(pc.disp_r).v[pix] = rd;
}
