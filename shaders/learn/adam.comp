#version 460
// Adam step over n parameters (AdamPush). Optionally fused with
// zeroing the gradient, which saves a fill per parameter group.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "learn/learn_interface.h"
#include "learn/adam.glsl"

layout(local_size_x = PX_ADAM_WG) in;
layout(push_constant) uniform Push { AdamPush pc; };
layout(constant_id = PX_SPEC_ADAM_ZERO) const uint ZERO = 0;

void main() {
  uint i = px_group_index() * PX_ADAM_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  PxF32 p = PxF32(pc.params), g = PxF32(pc.grads), m = PxF32(pc.m), v = PxF32(pc.v);
  float gi = g.v[i], mi = m.v[i], vi = v.v[i];
  p.v[i] = adam_update(p.v[i], gi, mi, vi, pc.lr, pc.beta1, pc.beta2, pc.eps, pc.bias1, pc.bias2);
  m.v[i] = mi;
  v.v[i] = vi;
  if (ZERO != 0u) g.v[i] = 0.0;
}
