#version 460
// Matching-cost volume. One invocation walks a run of PX_STEREO_COST_RUN
// pixels along a row for 16 consecutive disparities, keeping the 16 right
// features it needs in registers: stepping one pixel right shifts the window
// by one and loads one new right feature. On lavapipe every 32-bit word a
// shader loads or stores costs ~15 instructions per lane, while registers are
// nearly free, so this moves 8 words per 16 costs instead of 48.
// Census: Hamming distance of the descriptors; BT: Birchfield-Tomasi on the
// clipped x-Sobel plus BT on the intensity / 4 (OpenCV SGBM's pixel cost).
// Matches outside the right image, and padded disparities, cost out_cost.
// Past the row end a run writes the dummy pixel W*H (branch-free).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "common/px_wide.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_COST_WG) in;
layout(constant_id = PX_SPEC_STEREO_COST) const uint COST = PX_STEREO_COST_CENSUS;
layout(push_constant) uniform Push { StereoCostPush pc; };

uint bt(uint a, uint b) {
  // a, b: value | min << 8 | max << 16
  int u = int(a & 255u), u0 = int((a >> 8) & 255u), u1 = int(a >> 16);
  int v = int(b & 255u), v0 = int((b >> 8) & 255u), v1 = int(b >> 16);
  int c0 = max(0, max(u - v1, v0 - u));
  int c1 = max(0, max(v - u1, u0 - v));
  return uint(min(c0, c1));
}

uint cost(uvec2 fl, uvec2 fr) {
  if (COST == PX_STEREO_COST_CENSUS) return bitCount(fl.x ^ fr.x) + bitCount(fl.y ^ fr.y);
  return bt(fl.y, fr.y) + (bt(fl.x, fr.x) >> 2);
}

void main() {
  uint i = px_group_index() * PX_STEREO_COST_WG + gl_LocalInvocationID.x;
  const int W = int(pc.width);
  uint groups = pc.dpad >> 4, runs = (pc.width + PX_STEREO_COST_RUN - 1u) / PX_STEREO_COST_RUN;
  if (i >= pc.height * runs * groups) return;
  uint g = i % groups, rr = i / groups;
  uint y = rr / runs, x0 = (rr % runs) * PX_STEREO_COST_RUN;
  uint k0 = g * 16u, row = y * pc.width;
  PxU64 FL = PxU64(pc.feat_l), FR = PxU64(pc.feat_r);
  PxU64x2 C = PxU64x2(pc.cost);
  // win[j]: right feature of disparity k0 + j at the current pixel x, i.e.
  // of right pixel x - min_disp - k0 - j (clamped into the row; such
  // matches are out of range and cost out_cost anyway).
  uvec2 win[16];
  int xr0 = int(x0) - pc.min_disp - int(k0);
  [[unroll]] for (int j = 0; j < 16; ++j) win[j] = px_ld8(FR, row + uint(clamp(xr0 - j, 0, W - 1)));
  for (uint s = 0; s < PX_STEREO_COST_RUN; ++s) {
    int x = int(x0 + s);
    if (s > 0u) {
      [[unroll]] for (int j = 15; j > 0; --j) win[j] = win[j - 1];
      win[0] = px_ld8(FR, row + uint(clamp(x - pc.min_disp - int(k0), 0, W - 1)));
    }
    uvec2 fl = px_ld8(FL, row + uint(min(x, W - 1)));
    uvec4 w = uvec4(0);
    [[unroll]] for (uint j = 0; j < 16u; ++j) {
      int xr = x - pc.min_disp - int(k0 + j);
      uint c = (xr < 0 || xr >= W || k0 + j >= pc.ndisp) ? pc.out_cost : cost(fl, win[j]);
      w[j >> 2] |= c << (8u * (j & 3u));
    }
    uint pix = x < W ? row + uint(x) : pc.width * pc.height;
    px_st16(C, (pix * pc.dpad + k0) >> 4, w);
  }
}
