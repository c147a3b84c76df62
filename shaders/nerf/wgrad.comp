#version 460
// MLP weight gradients of one layer, dW = sum_s delta[s] (x) act[s], with a
// deterministic split-K: pass 0 writes partials [CHUNKS][MLP_PARAMS], pass 1
// sums them in fixed order. Bindings and shapes: nerf_interface.h (WgradPush).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_WGRAD_WG) in;
layout(push_constant) uniform Push { WgradPush pc; };
layout(binding = 0, std430) readonly buffer DeltaB { vec4 D[]; };
layout(binding = 1, std430) readonly buffer ActB { vec4 A[]; };
layout(binding = 2, std430) buffer PartB { vec4 part[]; };

void main() {
  if (pc.pass == 1) {
    uint j = px_group_index() * PX_NERF_WGRAD_WG + gl_LocalInvocationID.x;
    if (j >= PX_NERF_MLP_PARAMS / 4) return;
    vec4 s = vec4(0.0);
    for (uint k = 0; k < PX_NERF_WGRAD_CHUNKS; ++k) s += part[k * (PX_NERF_MLP_PARAMS / 4) + j];
    PxVec4(pc.grad).v[j] = s * pc.scale;
    return;
  }
  uint t = gl_GlobalInvocationID.x;
  uint o4s = pc.outs / 4, i4s = pc.ins / 4;
  if (t >= o4s * i4s) return;
  uint o4 = t / i4s, i4 = t % i4s;
  uint n = PxU32(pc.count).v[0];
  uint chunk = gl_WorkGroupID.y;
  uint per = (n + PX_NERF_WGRAD_CHUNKS - 1) / PX_NERF_WGRAD_CHUNKS;
  uint s0 = min(n, chunk * per), s1 = min(n, s0 + per);
  vec4 acc0 = vec4(0.0), acc1 = vec4(0.0), acc2 = vec4(0.0), acc3 = vec4(0.0);
  for (uint s = s0; s < s1; ++s) {
    vec4 d = D[s * o4s + o4];
    vec4 a = A[s * i4s + i4];
    acc0 += d.x * a;
    acc1 += d.y * a;
    acc2 += d.z * a;
    acc3 += d.w * a;
  }
  uint base = (chunk * PX_NERF_MLP_PARAMS + pc.w_offset) / 4 + (o4 * 4) * i4s + i4;
  part[base] = acc0;
  part[base + i4s] = acc1;
  part[base + 2 * i4s] = acc2;
  part[base + 3 * i4s] = acc3;
}
