#version 460
// Pass 1 of the features: full-precision gray into a padded raster (4
// replicated columns each side, stride a multiple of 4, so the census pass
// can read aligned uvec4 rows), and the 8-bit-scale gray for SGM's adaptive
// P2. One invocation per padded pixel; gl_WorkGroupID.z picks the image.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x = PX_STEREO_PREP_WG) in;
layout(push_constant) uniform Push { StereoPrepPush pc; };

void main() {
  uint i = px_group_index() * PX_STEREO_PREP_WG + gl_LocalInvocationID.x;
  uint S = pc.stride;
  if (i >= S * pc.height) return;
  bool right = gl_WorkGroupID.z != 0u;
  PxU32 im = PxU32(right ? pc.image_r : pc.image_l);
  uint y = i / S, xp = i % S;
  uint x = uint(clamp(int(xp) - PX_STEREO_PAD, 0, int(pc.width) - 1));
  uint j = (y * pc.width + x) * pc.channels;
  uint g;
  if (pc.channels < 3) g = im.v[j];
  // ITU-R 601 luma with integer weights: exact on every device.
  else g = (im.v[j] * 299u + im.v[j + 1] * 587u + im.v[j + 2] * 114u + 500u) / 1000u;
  PxU32(right ? pc.grayp_r : pc.grayp_l).v[i] = g;
  int xi = int(xp) - PX_STEREO_PAD;
  if (xi >= 0 && xi < int(pc.width)) PxU32(right ? pc.gray_r : pc.gray_l).v[y * pc.width + uint(xi)] = g >> pc.shift;
}
