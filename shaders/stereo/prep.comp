#version 460
// Pass 2 of the features, per 4 horizontally adjacent pixels: a census
// descriptor (up to 9x7 = 62 bits, border pixels replicated, bit order row
// by row skipping the centre, bit set where neighbour < centre) or packed
// Birchfield-Tomasi terms on the 8-bit intensity and its clipped x-Sobel
// (like OpenCV SGBM's prefilter). Census reads each window row as 3 aligned
// uvec4 of the padded gray: 21 loads for 4 pixels instead of 63 per pixel.
// gl_WorkGroupID.z picks the image.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "common/px_wide.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_PREP_WG) in;
layout(constant_id = PX_SPEC_STEREO_CW) const int CW = 9;
layout(constant_id = PX_SPEC_STEREO_CH) const int CH = 7;
layout(constant_id = PX_SPEC_STEREO_COST) const uint COST = PX_STEREO_COST_CENSUS;
layout(push_constant) uniform Push { StereoPrepPush pc; };

uint g8(PxU32 G, int x, int y) {
  x = clamp(x, 0, int(pc.width) - 1);
  y = clamp(y, 0, int(pc.height) - 1);
  return G.v[uint(y) * pc.stride + uint(x + PX_STEREO_PAD)] >> pc.shift;
}

uint sobel(PxU32 G, int x, int y) {
  int cap = int(pc.bt_cap);
  int g = int(g8(G, x + 1, y - 1)) - int(g8(G, x - 1, y - 1)) + 2 * (int(g8(G, x + 1, y)) - int(g8(G, x - 1, y))) +
          int(g8(G, x + 1, y + 1)) - int(g8(G, x - 1, y + 1));
  return uint(clamp(g, -cap, cap) + cap);
}

uint pack_bt(uint c, uint l, uint r) {
  uint hl = (c + l) >> 1, hr = (c + r) >> 1;
  uint mn = min(c, min(hl, hr)), mx = max(c, max(hl, hr));
  return c | (mn << 8) | (mx << 16);
}

void main() {
  uint gw = (pc.width + 3u) / 4u;
  uint i = px_group_index() * PX_STEREO_PREP_WG + gl_LocalInvocationID.x;
  if (i >= gw * pc.height) return;
  bool right = gl_WorkGroupID.z != 0u;
  PxU32 G = PxU32(right ? pc.grayp_r : pc.grayp_l);
  PxU64 F = PxU64(right ? pc.feat_r : pc.feat_l);
  int y = int(i / gw), x0 = int(i % gw) * 4;
  uvec2 f[4];
  if (COST == PX_STEREO_COST_CENSUS) {
    PxU64x2 G4 = PxU64x2(right ? pc.grayp_r : pc.grayp_l);
    // Padded columns x0 .. x0+11 hold image columns x0-4 .. x0+7.
    uint rowc = (uint(y) * pc.stride + uint(x0)) >> 2;
    uvec4 c4 = px_ld16(G4, rowc + 1u);  // centres: image columns x0 .. x0+3
    [[unroll]] for (int j = 0; j < 4; ++j) f[j] = uvec2(0);
    uint bit = 0;
    [[unroll]] for (int v = -CH / 2; v <= CH / 2; ++v) {
      uint r = (uint(clamp(y + v, 0, int(pc.height) - 1)) * pc.stride + uint(x0)) >> 2;
      uvec4 a = px_ld16(G4, r), b = px_ld16(G4, r + 1u), c = px_ld16(G4, r + 2u);
      uint row[12] = uint[12](a.x, a.y, a.z, a.w, b.x, b.y, b.z, b.w, c.x, c.y, c.z, c.w);
      [[unroll]] for (int u = -CW / 2; u <= CW / 2; ++u) {
        if (u == 0 && v == 0) continue;
        [[unroll]] for (int j = 0; j < 4; ++j) {
          uint s = row[j + u + PX_STEREO_PAD] < c4[j] ? 1u : 0u;
          if (bit < 32u) f[j].x |= s << bit;
          else f[j].y |= s << (bit - 32u);
        }
        ++bit;
      }
    }
  } else {
    [[unroll]] for (int j = 0; j < 4; ++j) {
      int x = x0 + j;
      f[j].x = pack_bt(g8(G, x, y), g8(G, x - 1, y), g8(G, x + 1, y));
      f[j].y = pack_bt(sobel(G, x, y), sobel(G, x - 1, y), sobel(G, x + 1, y));
    }
  }
  [[unroll]] for (int j = 0; j < 4; ++j)
    if (x0 + j < int(pc.width)) px_st8(F, uint(y) * pc.width + uint(x0 + j), f[j]);
}
