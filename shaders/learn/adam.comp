#version 460
// Adam step, PyTorch form: p -= lr * m_hat / (sqrt(v_hat) + eps), with a
// learning rate per parameter segment (AdamPush). Fused with zeroing the
// gradient, which saves a fill per parameter group.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "learn/learn_interface.h"

layout(local_size_x = PX_ADAM_WG) in;
layout(push_constant) uniform Push { AdamPush pc; };

void main() {
  uint i = px_group_index() * PX_ADAM_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  uint s = 0;
  for (uint k = 0; k + 1u < pc.segments; ++k) s += i >= pc.seg_end[k] ? 1u : 0u;
  float lr = pc.lr[s];
  uint start = s == 0u ? 0u : pc.seg_end[s - 1u];
  if (s == pc.head_seg && pc.period > 0u && (i - start) % pc.period < pc.head) lr = pc.head_lr;
  PxF32 p = PxF32(pc.params), g = PxF32(pc.grads), m = PxF32(pc.m), v = PxF32(pc.v);
  float gi = g.v[i];
  float mi = pc.beta1 * m.v[i] + (1.0 - pc.beta1) * gi;
  float vi = pc.beta2 * v.v[i] + (1.0 - pc.beta2) * gi * gi;
  m.v[i] = mi;
  v.v[i] = vi;
  p.v[i] -= lr * (mi / pc.bias1) / (sqrt(vi / pc.bias2) + pc.eps);
  if (pc.zero_grads != 0u) g.v[i] = 0.0;
}
