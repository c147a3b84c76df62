#version 460
// Adam step over one learning-rate segment, PyTorch form:
// p -= lr * m_hat / (sqrt(v_hat) + eps) (AdamPush). Optionally fused with
// zeroing the gradient, which saves a fill per parameter group.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "learn/learn_interface.h"

layout(local_size_x = PX_ADAM_WG) in;
layout(push_constant) uniform Push { AdamPush pc; };
layout(constant_id = PX_SPEC_ADAM_ZERO) const uint ZERO = 0;

void main() {
  uint j = px_group_index() * PX_ADAM_WG + gl_LocalInvocationID.x;
  if (j >= pc.n) return;
  uint i = pc.begin + j;
  float lr = pc.lr;
  if (pc.period > 0u) {
    // j mod period without integer division: a float quotient leaves a small
    // remainder error (a few periods at most), which a second float quotient
    // on the exact integer remainder and one correction each way remove.
    int P = int(pc.period);
    int r = int(j - uint(float(j) * pc.inv_period) * pc.period);
    r -= int(floor(float(r) * pc.inv_period)) * P;
    r += r < 0 ? P : 0;
    r -= r >= P ? P : 0;
    if (uint(r) < pc.head) lr = pc.head_lr;
  }
  PxF32 p = PxF32(pc.params), g = PxF32(pc.grads), m = PxF32(pc.m), v = PxF32(pc.v);
  float gi = g.v[i];
  float mi = pc.beta1 * m.v[i] + (1.0 - pc.beta1) * gi;
  float vi = pc.beta2 * v.v[i] + (1.0 - pc.beta2) * gi * gi;
  m.v[i] = mi;
  v.v[i] = vi;
  p.v[i] -= lr * (mi / pc.bias1) / (sqrt(vi / pc.bias2) + pc.eps);
  if (ZERO != 0u) g.v[i] = 0.0;
}
