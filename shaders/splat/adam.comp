#version 460
// Adam over the flat parameter buffer, one thread per float. Segments
// [seg_end[i-1], seg_end[i]) have their own lr; segment 4 (SH) uses lr[4]
// for the DC coefficient and lr[5] for the rest, with seg_end[5] holding the
// SH floats per Gaussian (K * 3).
//   in/out: params [n], m [n], v [n]; in: grads [n]
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatAdamPush pc; };

void main() {
  uint i = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  float lr;
  if (i < pc.seg_end[0]) lr = pc.lr[0];
  else if (i < pc.seg_end[1]) lr = pc.lr[1];
  else if (i < pc.seg_end[2]) lr = pc.lr[2];
  else if (i < pc.seg_end[3]) lr = pc.lr[3];
  else lr = ((i - pc.seg_end[3]) % pc.seg_end[5]) < 3u ? pc.lr[4] : pc.lr[5];
  PxF32 P = PxF32(pc.params), Gr = PxF32(pc.grads), M = PxF32(pc.m), V = PxF32(pc.v);
  float g = Gr.v[i];
  float m = pc.beta1 * M.v[i] + (1. - pc.beta1) * g;
  float v = pc.beta2 * V.v[i] + (1. - pc.beta2) * g * g;
  M.v[i] = m;
  V.v[i] = v;
  P.v[i] -= lr * (m / pc.bc1) / (sqrt(v / pc.bc2) + pc.eps);
}
