#version 460
// MLP weight gradients dW = sum_s delta[s] (x) act[s], deterministic split-K.
// pass 0: group (x: 4x4 tile block, y: chunk of samples, z: layer) writes
//         partials [CHUNKS][MLP_PARAMS];
// pass 1: grad [MLP_PARAMS] = scale * sum over chunks in fixed order.
//   layers [5] WgradLayer: delta [cap][outs], act [cap][ins]
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_WGRAD_WG) in;
layout(push_constant) uniform Push { WgradPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer LayerRef { WgradLayer l[]; };

void main() {
  uint t = gl_GlobalInvocationID.x;
  if (pc.pass == 1) {
    uint j = px_group_index() * PX_NERF_WGRAD_WG + gl_LocalInvocationID.x;
    if (j >= PX_NERF_MLP_PARAMS) return;
    PxF32 p = PxF32(pc.partials);
    float s = 0.0;
    for (uint k = 0; k < PX_NERF_WGRAD_CHUNKS; ++k) s += p.v[k * PX_NERF_MLP_PARAMS + j];
    PxF32(pc.grad).v[j] = s * pc.scale;
    return;
  }
  WgradLayer L = LayerRef(pc.layers).l[gl_WorkGroupID.z];
  uint o4s = L.outs / 4, i4s = L.ins / 4;
  if (t >= o4s * i4s) return;
  uint o4 = t / i4s, i4 = t % i4s;
  uint n = PxU32(pc.count).v[0];
  uint chunk = gl_WorkGroupID.y;
  uint per = (n + PX_NERF_WGRAD_CHUNKS - 1) / PX_NERF_WGRAD_CHUNKS;
  uint s0 = min(n, chunk * per), s1 = min(n, s0 + per);
  PxVec4 D = PxVec4(L.delta), A = PxVec4(L.act);
  vec4 acc0 = vec4(0.0), acc1 = vec4(0.0), acc2 = vec4(0.0), acc3 = vec4(0.0);
  for (uint s = s0; s < s1; ++s) {
    vec4 d = D.v[s * o4s + o4];
    vec4 a = A.v[s * i4s + i4];
    acc0 += d.x * a;
    acc1 += d.y * a;
    acc2 += d.z * a;
    acc3 += d.w * a;
  }
  PxVec4 out4 = PxVec4(pc.partials);
  uint base = (chunk * PX_NERF_MLP_PARAMS + L.w_offset) / 4 + (o4 * 4) * i4s + i4;
  out4.v[base] = acc0;
  out4.v[base + i4s] = acc1;
  out4.v[base + 2 * i4s] = acc2;
  out4.v[base + 3 * i4s] = acc3;
}
