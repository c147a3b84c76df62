#version 460
// Sample compaction: ray r keeps the first used[r] - used[r-1] of its marched
// samples (the ones compositing reaches), packed at that scanned offset and
// truncated at cap. Interface: CompactPush in nerf_interface.h.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_RAY_WG) in;
layout(push_constant) uniform Push { CompactPush pc; };

void main() {
  uint r = px_group_index() * PX_NERF_RAY_WG + gl_LocalInvocationID.x;
  if (r >= pc.n_rays) return;
  PxU32 used = PxU32(pc.used);
  uint end = used.v[r], begin = r > 0u ? used.v[r - 1u] : 0u;
  uvec4 info = floatBitsToUint(PxVec4(pc.src_rays).v[r]);
  uint kept = min(end, pc.cap) - min(begin, pc.cap);
  PxVec4 S = PxVec4(pc.src_samples), D = PxVec4(pc.samples);
  for (uint i = 0; i < kept; ++i) {
    D.v[2 * (begin + i)] = S.v[2 * (info.x + i)];
    D.v[2 * (begin + i) + 1] = S.v[2 * (info.x + i) + 1];
  }
  PxVec4(pc.rays).v[r] = uintBitsToFloat(uvec4(begin, kept, info.z, info.w));
  if (r == pc.n_rays - 1u) PxU32(pc.total).v[0] = min(end, pc.cap);
}
