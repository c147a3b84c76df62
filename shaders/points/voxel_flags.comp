#version 460
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "points/points_interface.h"
layout(local_size_x = PX_VOXEL_WG) in;
layout(push_constant) uniform Push { VoxelFlagPush pc; };
void main() {
  uint i = px_group_index() * PX_VOXEL_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  PxU32 k = PxU32(pc.keys);
  PxU32(pc.flags).v[i] = (i == 0u || k.v[i] != k.v[i - 1u]) ? 1u : 0u;
}
