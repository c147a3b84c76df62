#version 460
// iToF 4-phase demodulation, one pixel per thread (see active/tof.h).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "active/active_interface.h"

layout(local_size_x = PX_ACTIVE_WG) in;
layout(push_constant) uniform Push { TofDecodePush pc; };

const float PI = 3.14159265358979;

void main() {
  uint i = px_group_index() * PX_ACTIVE_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  PxF32 q = PxF32(pc.q);
  float q0 = q.v[i], q1 = q.v[pc.n + i], q2 = q.v[2u * pc.n + i], q3 = q.v[3u * pc.n + i];
  float re = q0 - q2, im = q1 - q3;
  float phi = atan(im, re);
  if (phi < 0.0) phi += 2.0 * PI;
  PxF32(pc.phase).v[i] = phi;
  PxF32(pc.amplitude).v[i] = 0.5 * length(vec2(re, im));
  PxF32(pc.offset).v[i] = 0.25 * (q0 + q1 + q2 + q3);
  PxF32(pc.depth).v[i] = phi * pc.scale;
}
