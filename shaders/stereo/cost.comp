#version 460
// Matching-cost volume: one invocation per pixel and 4 consecutive
// disparities, one uint word of four uint8 costs. Census: Hamming distance of
// the descriptors; BT: Birchfield-Tomasi on the clipped x-Sobel plus BT on
// the intensity / 4 (OpenCV SGBM's pixel cost). Matches outside the right
// image, and padded disparities, cost out_cost.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_COST_WG) in;
layout(push_constant) uniform Push { StereoCostPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxUVec2 { uvec2 v[]; };

uint bt(uint a, uint b) {
  // a, b: value | min << 8 | max << 16
  int u = int(a & 255u), u0 = int((a >> 8) & 255u), u1 = int(a >> 16);
  int v = int(b & 255u), v0 = int((b >> 8) & 255u), v1 = int(b >> 16);
  int c0 = max(0, max(u - v1, v0 - u));
  int c1 = max(0, max(v - u1, u0 - v));
  return uint(min(c0, c1));
}

void main() {
  uint i = px_group_index() * PX_STEREO_COST_WG + gl_LocalInvocationID.x;
  uint words = pc.dpad >> 2;
  if (i >= pc.width * pc.height * words) return;
  uint pix = i / words, k0 = (i % words) * 4u;
  int W = int(pc.width), x = int(pix % pc.width);
  uint row = pix - uint(x);
  PxUVec2 fL = PxUVec2(pc.feat_l), fR = PxUVec2(pc.feat_r);
  uvec2 fl = fL.v[pix];
  uint w = 0;
  for (uint j = 0; j < 4u; ++j) {
    uint k = k0 + j;
    int xr = x - pc.min_disp - int(k);
    uvec2 fr = fR.v[row + uint(clamp(xr, 0, W - 1))];  // unconditional: see sgm.comp
    uint c;
    if (pc.cost_kind == PX_STEREO_COST_CENSUS) c = bitCount(fl.x ^ fr.x) + bitCount(fl.y ^ fr.y);
    else c = bt(fl.y, fr.y) + (bt(fl.x, fr.x) >> 2);
    if (xr < 0 || xr >= W || k >= pc.ndisp) c = pc.out_cost;
    w |= c << (8u * j);
  }
  PxU32(pc.cost).v[i] = w;
}
