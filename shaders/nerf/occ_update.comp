#version 460
// Occupancy grid, cascades x res^3 cells (cascade c covers 0.5 +- 2^c / 2).
// pass 0: samples[i] = a random point in cell i (then field_fwd DENSITY fills values);
// pass 1: density[i] = max(decay * density[i], values[i] * min_step)  (optical thickness EMA);
// pass 2: bits (one thread per 32-bit word) = density > min(threshold, mean),
//         mean = (*mean) / cells, the reduce sum of density.
//   density/values [cells] float   bits [cells / 32] uint   samples [cells] 2 x vec4   mean [1]
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"
#include "nerf/nerf_ray.glsl"

layout(local_size_x = PX_NERF_OCC_WG) in;
layout(constant_id = PX_NERF_SPEC_PASS) const uint PASS = 0;
layout(push_constant) uniform Push { OccPush pc; };

void main() {
  uint i = px_group_index() * PX_NERF_OCC_WG + gl_LocalInvocationID.x;
  uint R = pc.res, cells = R * R * R * pc.cascades;
  if (PASS == 2) {
    if (i >= cells / 32u) return;
    float thr = min(pc.threshold, PxF32(pc.mean).v[0] / float(cells));
    PxF32 D = PxF32(pc.density);
    uint word = 0;
    for (uint b = 0; b < 32u; ++b)
      if (D.v[i * 32u + b] > thr) word |= 1u << b;
    PxU32(pc.bits).v[i] = word;
    return;
  }
  if (i >= cells) return;
  if (PASS == 0) {
    uint c = i / (R * R * R), j = i % (R * R * R);
    uvec3 q = uvec3(j % R, (j / R) % R, j / (R * R));
    uint h = px_hash(pc.seed * 0x27d4eb2du ^ px_hash(i));
    vec3 u = vec3(px_u01(h), px_u01(h), px_u01(h));
    vec3 p = ((vec3(q) + u) / float(R) - 0.5) * float(1u << c) + 0.5;
    PxVec4 S = PxVec4(pc.samples);
    S.v[2 * i] = vec4(p, 0.0);
    S.v[2 * i + 1] = vec4(0.0, 0.0, 1.0, 0.0);
    return;
  }
  PxF32 D = PxF32(pc.density);
  D.v[i] = max(D.v[i] * pc.decay, PxF32(pc.values).v[i] * pc.min_step);
}
