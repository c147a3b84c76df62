#version 460
// Matching-cost volume: one invocation per pixel and 8 consecutive
// disparities, one uvec2 of eight uint8 costs. Census: Hamming distance of
// the descriptors; BT: Birchfield-Tomasi on the clipped x-Sobel plus BT on
// the intensity / 4 (OpenCV SGBM's pixel cost). Matches outside the right
// image, and padded disparities, cost out_cost. The 8 right pixels are read
// as 5 aligned uvec4 (pixel pairs) and picked by parity, branch-free: on
// lavapipe each load instruction is the cost.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_COST_WG) in;
layout(constant_id = PX_SPEC_STEREO_COST) const uint COST = PX_STEREO_COST_CENSUS;
layout(push_constant) uniform Push { StereoCostPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxUVec2 { uvec2 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxUVec4 { uvec4 v[]; };

uint bt(uint a, uint b) {
  // a, b: value | min << 8 | max << 16
  int u = int(a & 255u), u0 = int((a >> 8) & 255u), u1 = int(a >> 16);
  int v = int(b & 255u), v0 = int((b >> 8) & 255u), v1 = int(b >> 16);
  int c0 = max(0, max(u - v1, v0 - u));
  int c1 = max(0, max(v - u1, u0 - v));
  return uint(min(c0, c1));
}

uvec2 pick(uvec4 P[5], uint o) { return (o & 1u) == 0u ? P[o >> 1].xy : P[o >> 1].zw; }

void main() {
  uint i = px_group_index() * PX_STEREO_COST_WG + gl_LocalInvocationID.x;
  uint groups = pc.dpad >> 3;
  uint npix = pc.width * pc.height;
  if (i >= npix * groups) return;
  uint pix = i / groups, k0 = (i % groups) * 8u;
  int W = int(pc.width), x = int(pix % pc.width);
  uvec2 fl = PxUVec2(pc.feat_l).v[pix];
  PxUVec4 F4 = PxUVec4(pc.feat_r);
  // Right pixels x - min_disp - k0 - j, j = 7..0, are 8 consecutive pixels
  // starting at global index gb; pair pb holds pixels 2pb, 2pb+1.
  int gb = int(pix) - pc.min_disp - int(k0) - 7;
  int pb = gb >> 1, par = gb - 2 * pb;
  uvec4 P[5];
  [[unroll]] for (int t = 0; t < 5; ++t) P[t] = F4.v[clamp(pb + t, 0, int(npix / 2u))];
  uvec2 w = uvec2(0);
  [[unroll]] for (uint j = 0; j < 8u; ++j) {
    uvec2 fr = par == 0 ? pick(P, 7u - j) : pick(P, 8u - j);
    uint c;
    if (COST == PX_STEREO_COST_CENSUS) c = bitCount(fl.x ^ fr.x) + bitCount(fl.y ^ fr.y);
    else c = bt(fl.y, fr.y) + (bt(fl.x, fr.x) >> 2);
    int xr = x - pc.min_disp - int(k0 + j);
    if (xr < 0 || xr >= W || k0 + j >= pc.ndisp) c = pc.out_cost;
    w[j >> 2] |= c << (8u * (j & 3u));
  }
  PxUVec2(pc.cost).v[i] = w;
}
