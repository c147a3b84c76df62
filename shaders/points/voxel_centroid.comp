#version 460
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "points/points_interface.h"
layout(local_size_x = PX_VOXEL_WG) in;
layout(push_constant) uniform Push { VoxelCentroidPush pc; };
void main() {
  uint i = px_group_index() * PX_VOXEL_WG + gl_LocalInvocationID.x;
  if (i >= pc.n || PxU32(pc.flags).v[i] == 0u) return;
  PxVec3 pos = PxVec3(pc.pos);
  PxU32 vals = PxU32(pc.vals), flags = PxU32(pc.flags);
  vec3 s = pos.v[vals.v[i]];
  uint j = i + 1u;
  for (; j < pc.n && flags.v[j] == 0u; ++j) s += pos.v[vals.v[j]];
  PxVec3(pc.dst).v[PxU32(pc.seg).v[i]] = s / float(j - i);
}
