#version 460
// Two-phase density inference: one segment of each marched ray (SplitPush in
// nerf_interface.h). Phase 0: samples [0, prefix); phase 1: [prefix, count)
// of the rays the prefix left open (not flagged stopped in the carry).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_RAY_WG) in;
layout(constant_id = PX_NERF_SPEC_PASS) const uint PASS = 0;
layout(push_constant) uniform Push { SplitPush pc; };

void main() {
  uint r = px_group_index() * PX_NERF_RAY_WG + gl_LocalInvocationID.x;
  if (r >= pc.n_rays) return;
  uvec4 info = floatBitsToUint(PxVec4(pc.src_rays).v[r]);
  uint first = 0u, len = min(info.y, pc.prefix);
  if (pc.phase != 0u) {
    bool open = PxVec4(pc.carry).v[2u * r + 1u].z == 0.0;
    first = pc.prefix;
    len = open && info.y > pc.prefix ? info.y - pc.prefix : 0u;
  }
  if (PASS == 0) {
    PxU32(pc.counts).v[r] = len;
    return;
  }
  uint end = PxU32(pc.counts).v[r], begin = end - len;
  PxVec4 S = PxVec4(pc.src_samples), D = PxVec4(pc.samples);
  for (uint i = 0; i < len; ++i) {
    D.v[2u * (begin + i)] = S.v[2u * (info.x + first + i)];
    D.v[2u * (begin + i) + 1u] = S.v[2u * (info.x + first + i) + 1u];
  }
  PxVec4(pc.rays).v[r] = uintBitsToFloat(uvec4(begin, len, info.z, info.w));
  if (r == pc.n_rays - 1u) PxU32(pc.total).v[0] = end;
}
