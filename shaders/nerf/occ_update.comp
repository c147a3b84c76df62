#version 460
// Occupancy grid, cascades x res^3 cells (cascade c covers 0.5 +- 2^c / 2).
// pass 0: samples: one random point per cell (ALL), or instant-ngp's sparse
//         set after warm-up: per cascade, res^3/4 cells drawn uniformly and
//         res^3/4 drawn among the occupied ones (up to 10 tries each); the
//         cell index rides in samples[2i].w (as a float: exact below 2^24). field_fwd DENSITY then fills values;
// pass 1: ALL: density[i] = max(decay * density[i], values[i] * min_step)
//         (optical thickness EMA); sparse: density[i] *= decay;
// pass 2 (sparse): density[cell] = max(density[cell], value * min_step) per
//         sample; a uint atomicMax orders them as floats since they are >= 0;
// pass 3: bits (one thread per 32-bit word) = density > min(threshold, mean),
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
  uint R = pc.res, per = R * R * R, cells = per * pc.cascades;
  float thr = min(pc.threshold, PxF32(pc.mean).v[0] / float(cells));
  PxF32 D = PxF32(pc.density);
  if (PASS == 3) {
    if (i >= cells / 32u) return;
    uint word = 0;
    for (uint b = 0; b < 32u; ++b)
      if (D.v[i * 32u + b] > thr) word |= 1u << b;
    PxU32(pc.bits).v[i] = word;
    return;
  }
  if (i >= cells) return;
  uint c = i / per, j = i % per;
  PxVec4 S = PxVec4(pc.samples);
  if (PASS == 0) {
    if (pc.all == 0u && j >= per / 2u) return;  // unused slot
    uint h = px_hash(pc.seed * 0x27d4eb2du ^ px_hash(i));
    uint cell = j;
    if (pc.all == 0u) {
      cell = px_hash(h ^ 0x5bd1e995u) % per;
      for (uint t = 1; j >= per / 4u && t < 10u && !(D.v[c * per + cell] > thr); ++t)
        cell = px_hash(h + t * 0x68e31da4u) % per;
    }
    uvec3 q = uvec3(cell % R, (cell / R) % R, cell / (R * R));
    vec3 u = vec3(px_u01(h), px_u01(h), px_u01(h));
    vec3 p = ((vec3(q) + u) / float(R) - 0.5) * float(1u << c) + 0.5;
    S.v[2 * i] = vec4(p, float(c * per + cell));
    S.v[2 * i + 1] = vec4(0.0, 0.0, 1.0, 0.0);
    return;
  }
  if (PASS == 1) {
    D.v[i] = pc.all != 0u ? max(D.v[i] * pc.decay, PxF32(pc.values).v[i] * pc.min_step) : D.v[i] * pc.decay;
    return;
  }
  if (j >= per / 2u) return;
  float v = PxF32(pc.values).v[i] * pc.min_step;
  atomicMax(PxU32(pc.density).v[uint(S.v[2 * i].w)], floatBitsToUint(v));
}
