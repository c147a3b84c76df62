#version 460
// Winner-takes-all over the aggregated costs (or raw costs for BM), one
// invocation per pixel, reading the pixel's DP costs once into registers
// (DP is a specialization constant, so every index below is static: on
// lavapipe registers are nearly free and each loaded word costs ~15
// instructions per lane). Outputs:
//  - left disparity with parabolic subpixel refinement and the uniqueness
//    test (as OpenCV: invalid when some S(d), |d - best| > 1, has
//    S(d) * (100 - ratio) < S(best) * 100); NaN where invalid;
//  - a confidence (S2 - S1) / S2, S2 the best cost outside best+-1;
//  - the right view's winner as OpenCV's SGBM finds it: each left pixel x
//    with best index k offers (S1, k) to right pixel x - min_disp - k and the
//    smallest offer wins (atomicMin on S1 << 10 | k; disp_r is cleared to
//    0xffffffff first). The left-right check runs after, on the host.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_WTA_WG) in;
layout(push_constant) uniform Push { StereoWtaPush pc; };
// 0: uint16 SGM sums; 1: the uint8 cost volume itself (block matching).
layout(constant_id = PX_SPEC_STEREO_VOL8) const uint VOL8 = 0;
layout(constant_id = PX_SPEC_STEREO_KD) const uint DP = 64;  // padded disparities (pc.dpad), multiple of 16
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxUVec4 { uvec4 v[]; };

const uint BIG = 0xffffffffu;
const uint PER = VOL8 != 0u ? 16u : 8u;  // costs per uvec4
const uint NW = DP / PER;

void main() {
  uint pix = px_group_index() * PX_STEREO_WTA_WG + gl_LocalInvocationID.x;
  if (pix >= pc.width * pc.height) return;
  PxUVec4 s4 = PxUVec4(pc.sum);
  uvec4 w[NW];
  [[unroll]] for (uint c = 0; c < NW; ++c) w[c] = s4.v[pix * NW + c];
  const uint D = pc.ndisp;
  uint best = BIG, bi = 0;
  [[unroll]] for (uint k = 0; k < DP; ++k) {
    uint v = VOL8 != 0u ? (w[k / 16u][(k >> 2) & 3u] >> (8u * (k & 3u))) & 255u
                        : (w[k / 8u][(k >> 1) & 3u] >> (16u * (k & 1u))) & 0xffffu;
    bool take = k < D && v < best;  // strict: ties keep the smallest d
    best = take ? v : best;
    bi = take ? k : bi;
  }
  uint second = BIG, a = 0, b = 0;
  [[unroll]] for (uint k = 0; k < DP; ++k) {
    uint v = VOL8 != 0u ? (w[k / 16u][(k >> 2) & 3u] >> (8u * (k & 3u))) & 255u
                        : (w[k / 8u][(k >> 1) & 3u] >> (16u * (k & 1u))) & 0xffffu;
    if (k < D && (k + 1u < bi || k > bi + 1u)) second = min(second, v);
    a = k + 1u == bi ? v : a;
    b = k == bi + 1u ? v : b;
  }
  float d = float(int(bi) + pc.min_disp);
  if (pc.subpixel != 0u && bi > 0u && bi + 1u < D) {
    int denom = int(a) + int(b) - 2 * int(best);
    if (denom > 0) d += float(int(a) - int(b)) / float(2 * denom);
  }
  bool unique = pc.uniqueness == 0u || second == BIG ||
                second * (100u - pc.uniqueness) >= best * 100u;
  PxF32(pc.disp).v[pix] = unique ? d : uintBitsToFloat(0x7fc00000u);
  PxF32(pc.conf).v[pix] = second == BIG ? 1.0 : (second == 0u ? 0.0 : float(second - best) / float(second));
  int x = int(pix % pc.width), xr = x - pc.min_disp - int(bi);
  if (xr >= 0 && xr < int(pc.width)) atomicMin(PxU32(pc.disp_r).v[pix - uint(x) + uint(xr)], (best << 10) | bi);
}
