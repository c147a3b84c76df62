#version 460
// Per-pixel matching features for one image: intensity on the 8-bit scale
// (for the adaptive P2 and BT) and either a census descriptor (up to 9x7 = 62
// bits, border pixels replicated) or packed Birchfield-Tomasi terms on the
// intensity and its clipped x-Sobel (like OpenCV SGBM's prefilter).
// One invocation per pixel.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_PREP_WG) in;
layout(push_constant) uniform Push { StereoPrepPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxUVec2 { uvec2 v[]; };

// Full-precision gray value at a clamped pixel.
uint gray_full(int x, int y) {
  x = clamp(x, 0, int(pc.width) - 1);
  y = clamp(y, 0, int(pc.height) - 1);
  PxU32 im = PxU32(pc.image);
  uint i = (uint(y) * pc.width + uint(x)) * pc.channels;
  if (pc.channels < 3) return im.v[i];
  // ITU-R 601 luma with integer weights: exact on every device.
  return (im.v[i] * 299u + im.v[i + 1] * 587u + im.v[i + 2] * 114u + 500u) / 1000u;
}
uint gray8(int x, int y) { return gray_full(x, y) >> pc.shift; }

uint sobel(int x, int y) {
  int cap = int(pc.bt_cap);
  int g = int(gray8(x + 1, y - 1)) - int(gray8(x - 1, y - 1)) + 2 * (int(gray8(x + 1, y)) - int(gray8(x - 1, y))) +
          int(gray8(x + 1, y + 1)) - int(gray8(x - 1, y + 1));
  return uint(clamp(g, -cap, cap) + cap);
}

uint pack_bt(uint c, uint l, uint r) {
  uint hl = (c + l) >> 1, hr = (c + r) >> 1;
  uint mn = min(c, min(hl, hr)), mx = max(c, max(hl, hr));
  return c | (mn << 8) | (mx << 16);
}

void main() {
  uint i = px_group_index() * PX_STEREO_PREP_WG + gl_LocalInvocationID.x;
  if (i >= pc.width * pc.height) return;
  int x = int(i % pc.width), y = int(i / pc.width);
  PxU32(pc.gray).v[i] = gray8(x, y);
  uvec2 f = uvec2(0);
  if (pc.cost == PX_STEREO_COST_CENSUS) {
    uint c = gray_full(x, y);
    int rw = int(pc.census_w) / 2, rh = int(pc.census_h) / 2;
    uint bit = 0;
    for (int v = -rh; v <= rh; ++v)
      for (int u = -rw; u <= rw; ++u) {
        if (u == 0 && v == 0) continue;
        if (gray_full(x + u, y + v) < c) {
          if (bit < 32) f.x |= 1u << bit;
          else f.y |= 1u << (bit - 32);
        }
        ++bit;
      }
  } else {
    f.x = pack_bt(gray8(x, y), gray8(x - 1, y), gray8(x + 1, y));
    f.y = pack_bt(sobel(x, y), sobel(x - 1, y), sobel(x + 1, y));
  }
  PxUVec2(pc.feat).v[i] = f;
}
