#version 460
// Memory-access probe for `parallax bench memory`: each invocation does a
// uvec4 or uint read-modify-write at its own index, through a storage-buffer
// binding or a buffer reference (PX_SPEC_PROBE_MODE). On lavapipe every memory
// instruction is a loop over lanes, so the modes differ in cost per lane.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "gpu/gpu_interface.h"

layout(local_size_x = PX_MEM_PROBE_WG) in;
layout(constant_id = PX_SPEC_PROBE_MODE) const uint MODE = 0;  // 0 binding uvec4, 1 address uvec4, 2 binding uint, 3 address uint
layout(push_constant) uniform Push { GpuMemProbePush pc; };
layout(set = 0, binding = 0, std430) buffer B4 { uvec4 b4[]; };
layout(set = 0, binding = 1, std430) buffer B1 { uint b1[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxUVec4 { uvec4 v[]; };

void main() {
  // 16 elements per invocation, lanes adjacent: the per-invocation overhead
  // is amortised and the loop body is the access itself.
  uint i0 = px_group_index() * PX_MEM_PROBE_ITEMS + gl_LocalInvocationID.x;
  PxUVec4 r4 = PxUVec4(pc.addr4);
  PxU32 r1 = PxU32(pc.addr1);
  for (uint t = 0; t < PX_MEM_PROBE_ITEMS / PX_MEM_PROBE_WG; ++t) {
    uint j = min(i0 + PX_MEM_PROBE_WG * t, pc.n - 1u);
    if (MODE == 0u) b4[j] += uvec4(1u);
    else if (MODE == 1u) r4.v[j] += uvec4(1u);
    else if (MODE == 2u) b1[j] += 1u;
    else r1.v[j] += 1u;
  }
}
