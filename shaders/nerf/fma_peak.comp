#version 460
// Peak-FMA microkernel for `parallax bench nerf`: 8 independent vec4 FMA
// chains per thread, ITERS iterations, no memory traffic except one store.
//   dst [threads] float
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_FMA_WG) in;
layout(push_constant) uniform Push { FmaPush pc; };

void main() {
  uint i = px_group_index() * PX_NERF_FMA_WG + gl_LocalInvocationID.x;
  vec4 a0 = vec4(i) * 1e-7, a1 = a0 + 0.1, a2 = a0 + 0.2, a3 = a0 + 0.3;
  vec4 a4 = a0 + 0.4, a5 = a0 + 0.5, a6 = a0 + 0.6, a7 = a0 + 0.7;
  vec4 m = vec4(pc.mul), c = vec4(pc.add);
  for (uint k = 0; k < pc.iters; ++k) {
    a0 = fma(a0, m, c); a1 = fma(a1, m, c); a2 = fma(a2, m, c); a3 = fma(a3, m, c);
    a4 = fma(a4, m, c); a5 = fma(a5, m, c); a6 = fma(a6, m, c); a7 = fma(a7, m, c);
  }
  vec4 s = ((a0 + a1) + (a2 + a3)) + ((a4 + a5) + (a6 + a7));
  PxF32(pc.dst).v[i] = s.x + s.y + s.z + s.w;
}
