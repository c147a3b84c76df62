#version 460
// Deterministic block reduce: each thread folds a fixed strided set, then a
// fixed shared-memory tree; no atomics, so float sums are bit-identical per run.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "gpu/gpu_interface.h"

layout(local_size_x = PX_REDUCE_WG) in;
layout(constant_id = PX_SPEC_REDUCE_OP) const uint OP = 0;
layout(constant_id = PX_SPEC_SCALAR) const uint SCALAR = 0;
layout(push_constant) uniform Push { ReducePush pc; };

shared uint s_acc[PX_REDUCE_WG];

uint identity() {
  if (OP == 0) return SCALAR == 2 ? floatBitsToUint(0.0) : 0u;
  if (OP == 1) return SCALAR == 0 ? 0xffffffffu : SCALAR == 1 ? 0x7fffffffu : floatBitsToUint(uintBitsToFloat(0x7f800000u));
  return SCALAR == 0 ? 0u : SCALAR == 1 ? 0x80000000u : floatBitsToUint(uintBitsToFloat(0xff800000u));
}

uint combine(uint a, uint b) {
  if (SCALAR == 0) return OP == 0 ? a + b : OP == 1 ? min(a, b) : max(a, b);
  if (SCALAR == 1) {
    int x = int(a), y = int(b);
    return uint(OP == 0 ? x + y : OP == 1 ? min(x, y) : max(x, y));
  }
  float x = uintBitsToFloat(a), y = uintBitsToFloat(b);
  return floatBitsToUint(OP == 0 ? x + y : OP == 1 ? min(x, y) : max(x, y));
}

void main() {
  uint g = px_group_index();
  uint base = g * PX_REDUCE_BLOCK;
  if (base >= pc.n) return;
  uint lid = gl_LocalInvocationID.x;
  PxU32 src = PxU32(pc.src);
  uint acc = identity();
  for (uint k = 0; k < PX_REDUCE_ITEMS; ++k) {
    uint i = base + k * PX_REDUCE_WG + lid;
    if (i < pc.n) acc = combine(acc, src.v[i]);
  }
  s_acc[lid] = acc;
  barrier();
  for (uint off = PX_REDUCE_WG / 2; off > 0; off >>= 1) {
    if (lid < off) s_acc[lid] = combine(s_acc[lid], s_acc[lid + off]);
    barrier();
  }
  if (lid == 0) PxU32(pc.dst).v[g] = s_acc[0];
}
