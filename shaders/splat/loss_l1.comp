#version 460
// L1 photometric loss and its gradient, one thread per pixel:
//   grad_image = l1_weight * sign(pred - target) (rgb), and a per-workgroup
//   sum of |pred - target| in a fixed order (bit-identical reruns).
//   in : out_color [P][4], target [P][4]
//   out: grad_image [P][4], loss_parts [ceil(P / 256)][2] (sum |d|, sum d^2)
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatPush pc; };
shared vec2 s_sum[PX_SPLAT_WG];

void main() {
  uint wg = px_group_index();
  uint i = wg * PX_SPLAT_WG + gl_LocalInvocationID.x;
  SplatFrame F = PxSplatFrame(pc.frame).f;
  float e = 0., e2 = 0.;
  if (i < pc.n) {
    PxF32 o = PxF32(F.out_color), t = PxF32(F.target), gi = PxF32(F.grad_image);
    for (uint c = 0; c < 3u; ++c) {
      float d = o.v[4 * i + c] - t.v[4 * i + c];
      e += abs(d);
      e2 += d * d;
      gi.v[4 * i + c] = F.l1_weight * sign(d);
    }
    gi.v[4 * i + 3] = 0.;
  }
  vec2 sg = subgroupAdd(vec2(e, e2));
  if (subgroupElect()) s_sum[gl_SubgroupID] = sg;
  barrier();
  if (gl_LocalInvocationID.x == 0u) {
    vec2 s = vec2(0.);
    for (uint k = 0; k < gl_NumSubgroups; ++k) s += s_sum[k];
    PxF32(F.loss_parts).v[2 * wg] = s.x;
    PxF32(F.loss_parts).v[2 * wg + 1] = s.y;
  }
}
