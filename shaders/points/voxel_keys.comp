#version 460
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "points/points_interface.h"
layout(local_size_x = PX_VOXEL_WG) in;
layout(push_constant) uniform Push { VoxelKeyPush pc; };
void main() {
  uint i = px_group_index() * PX_VOXEL_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  uvec3 c = uvec3(max(PxVec3(pc.pos).v[i] * pc.inv_voxel, vec3(0.0)));
  PxU32(pc.keys).v[i] = c.x + pc.nx * (c.y + pc.ny * c.z);
  PxU32(pc.vals).v[i] = i;
}
