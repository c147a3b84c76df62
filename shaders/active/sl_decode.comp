#version 460
// N-step phase + Gray-code decode, one pixel per thread (see active/structured_light.h).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "active/active_interface.h"

layout(local_size_x = PX_ACTIVE_WG) in;
layout(push_constant) uniform Push { SlDecodePush pc; };

const float PI = 3.14159265358979;

void main() {
  uint i = px_group_index() * PX_ACTIVE_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  PxF32 cap = PxF32(pc.captures);
  float C = 0.0, S = 0.0, A = 0.0;
  for (uint k = 0; k < pc.steps; ++k) {
    float v = cap.v[k * pc.n + i];
    float d = 2.0 * PI * float(k) / float(pc.steps);
    C += v * cos(d);
    S += v * sin(d);
    A += v;
  }
  float phi = atan(-S, C);
  if (phi < 0.0) phi += 2.0 * PI;
  float B = 2.0 / float(pc.steps) * length(vec2(C, S));
  A /= float(pc.steps);
  PxF32(pc.wrapped).v[i] = phi;
  PxF32(pc.modulation).v[i] = B;
  PxF32(pc.offset).v[i] = A;
  float un = phi;
  if (B < pc.min_modulation) {
    un = uintBitsToFloat(0x7fc00000u);  // NaN
  } else if (pc.bits > 0) {
    uint g = 0;
    for (uint b = 0; b < pc.bits; ++b) g = (g << 1) | (cap.v[(pc.steps + b) * pc.n + i] > A ? 1u : 0u);
    uint half_ = g;
    for (uint s = g >> 1; s != 0u; s >>= 1) half_ ^= s;
    float coarse = PI * (float(half_) + 0.5);
    un = phi + 2.0 * PI * round((coarse - phi) / (2.0 * PI));
  }
  PxF32(pc.unwrapped).v[i] = un;
}
