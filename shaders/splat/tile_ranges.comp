#version 460
// Per-tile ranges of the sorted keys, one thread per intersection.
//   in : keys [M] sorted by (tile, depth)
//   out: ranges [T][2] [start, end); tiles without keys keep the fill (0, 0)
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatPush pc; };

void main() {
  uint i = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  SplatFrame F = PxSplatFrame(pc.frame).f;
  PxU32 keys = PxU32(F.keys), ranges = PxU32(F.ranges);
  uint tile = keys.v[i] >> F.key_depth_bits;
  if (i == 0u) ranges.v[2 * tile] = 0u;
  else {
    uint prev = keys.v[i - 1u] >> F.key_depth_bits;
    if (prev != tile) {
      ranges.v[2 * prev + 1] = i;
      ranges.v[2 * tile] = i;
    }
  }
  if (i == pc.n - 1u) ranges.v[2 * tile + 1] = pc.n;
}
