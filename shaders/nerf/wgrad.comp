#version 460
// MLP weight gradients of one layer, dW = sum_s delta[s] (x) act[s], with a
// deterministic split-K: pass 0 writes partials [CHUNKS][MLP_PARAMS], pass 1
// sums them in fixed order. Bindings and shapes: nerf_interface.h (WgradPush).
// Pass 0: one workgroup per (4*TO4) x 16 tile of dW, one lane per chunk of
// samples; a 16x16 tile costs 8 vec4 loads per 256 FMAs (llvmpipe pays per
// word loaded, so large register tiles win).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_WGRAD_CHUNKS) in;
layout(constant_id = PX_NERF_SPEC_TILE) const uint TO4 = 4;  // vec4 rows of outputs per tile: 4, or 1 (4-output layer)
layout(push_constant) uniform Push { WgradPush pc; };
layout(binding = 0, std430) readonly buffer DeltaB { vec4 D[]; };
layout(binding = 1, std430) readonly buffer ActB { vec4 A[]; };
layout(binding = 2, std430) buffer PartB { vec4 part[]; };

void main() {
  if (pc.pass == 1) {
    uint j = px_group_index() * PX_NERF_WGRAD_CHUNKS + gl_LocalInvocationID.x;
    if (j >= PX_NERF_MLP_PARAMS / 4) return;
    vec4 s = vec4(0.0);
    for (uint k = 0; k < PX_NERF_WGRAD_CHUNKS; ++k) s += part[k * (PX_NERF_MLP_PARAMS / 4) + j];
    PxVec4(pc.grad).v[j] = s * pc.scale;
    return;
  }
  uint o4s = pc.outs / 4, i4s = pc.ins / 4;
  uint ot = gl_WorkGroupID.x / (i4s / 4), it = gl_WorkGroupID.x % (i4s / 4);
  uint chunk = gl_LocalInvocationID.x;
  uint n = PxU32(pc.count).v[0];
  uint per = (n + PX_NERF_WGRAD_CHUNKS - 1) / PX_NERF_WGRAD_CHUNKS;
  uint s0 = min(n, chunk * per), s1 = min(n, s0 + per);
  vec4 acc[16][4];
  [[unroll]] for (uint r = 0; r < 16; ++r)
    [[unroll]] for (uint k = 0; k < 4; ++k) acc[r][k] = vec4(0.0);
  for (uint s = s0; s < s1; ++s) {
    vec4 d[4], a[4];
    [[unroll]] for (uint r = 0; r < TO4; ++r) d[r] = D[s * o4s + ot * TO4 + r];
    [[unroll]] for (uint k = 0; k < 4; ++k) a[k] = A[s * i4s + it * 4 + k];
    [[unroll]] for (uint r = 0; r < TO4; ++r)
      [[unroll]] for (uint c = 0; c < 4; ++c)
        [[unroll]] for (uint k = 0; k < 4; ++k) acc[r * 4 + c][k] += d[r][c] * a[k];
  }
  uint base = (chunk * PX_NERF_MLP_PARAMS + pc.w_offset) / 4 + it * 4;
  [[unroll]] for (uint r = 0; r < TO4 * 4; ++r)
    [[unroll]] for (uint k = 0; k < 4; ++k) part[base + ((ot * TO4) * 4 + r) * i4s + k] = acc[r][k];
}
