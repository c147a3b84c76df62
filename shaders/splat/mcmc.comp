#version 460
// MCMC position noise (SplatMcmcPush in splat_interface.h), after the Adam
// step as in 3DGS-MCMC (the regularisers' gradients are in project_bwd).
//   in : means, scales, quats, opacities
//   out: means (+= noise)
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatMcmcPush pc; };

// PCG hash (O'Neill): a counter-based stream, so reruns are identical.
uint pcg(uint v) {
  uint s = v * 747796405u + 2891336453u;
  uint w = ((s >> ((s >> 28u) + 4u)) ^ s) * 277803737u;
  return (w >> 22u) ^ w;
}
float u01(uint h) { return (float(h >> 8) + 0.5) * (1. / 16777216.); }

void main() {
  uint g = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  if (g >= pc.n) return;
  SplatFrame F = PxSplatFrame(pc.frame).f;
  float o = 1. / (1. + exp(-PxF32(F.opacities).v[g]));
  vec3 s = exp(ld3(F.scales, g));

  // z ~ N(0, I) by Box-Muller from four hashed uniforms (one spare).
  uint h = pcg(pc.seed ^ pcg(g));
  float u1 = u01(h), u2 = u01(pcg(h + 1u)), u3 = u01(pcg(h + 2u)), u4 = u01(pcg(h + 3u));
  float r1 = sqrt(-2. * log(u1)), r2 = sqrt(-2. * log(u3));
  vec3 z = vec3(r1 * cos(6.2831853 * u2), r1 * sin(6.2831853 * u2), r2 * cos(6.2831853 * u4));
  vec4 q = ld4(F.quats, g);
  float qn = length(q);
  mat3 M = quat_rot(qn > 0. ? q / qn : vec4(1., 0., 0., 0.)) * mat3(s.x, 0., 0., 0., s.y, 0., 0., 0., s.z);
  float k = pc.noise / (1. + exp(-100. * (1. - o - 0.995)));
  vec3 d = k * (M * (transpose(M) * z));
  PxF32 mp = PxF32(F.means);
  for (uint a = 0; a < 3u; ++a) mp.v[3 * g + a] += d[a];
}
