#version 460
// iToF 4-phase demodulation of one or two frequencies, dual-frequency
// unwrapping and the amplitude mask, one pixel per thread (see active/tof.h).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "active/active_interface.h"

layout(local_size_x = PX_ACTIVE_WG) in;
layout(push_constant) uniform Push { TofDecodePush pc; };
layout(binding = 0, std430) readonly buffer Q { vec4 q[]; };
layout(binding = 1, std430) writeonly buffer Frame { vec4 frame[]; };
layout(binding = 2, std430) writeonly buffer Depth { float depth[]; };

const float PI = 3.14159265358979;

// (phase, amplitude, offset) of Q0, Q90, Q180, Q270.
vec3 demodulate(vec4 s) {
  float re = s.x - s.z, im = s.y - s.w;
  float phi = atan(im, re);
  if (phi < 0.0) phi += 2.0 * PI;
  return vec3(phi, 0.5 * length(vec2(re, im)), 0.25 * (s.x + s.y + s.z + s.w));
}

void main() {
  uint i = px_group_index() * PX_ACTIVE_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  vec3 a = demodulate(q[i]);
  float d1 = a.x * pc.scale1;
  frame[i] = vec4(a, d1);
  float z = d1;
  if (pc.freqs == 2u) {
    // As unwrap_dual: the wrap count pair whose depths agree best, averaged by 1 / r^2.
    float d2 = demodulate(q[pc.n + i]).x * pc.scale2;
    float w1 = 1.0 / (pc.r1 * pc.r1), w2 = 1.0 / (pc.r2 * pc.r2);
    float best = 1e30;
    int n1max = int(ceil(pc.range / pc.r1));
    for (int n1 = 0; n1 < n1max; ++n1) {
      float za = d1 + float(n1) * pc.r1;
      if (za >= pc.range) break;
      float zb = d2 + max(0.0, round((za - d2) / pc.r2)) * pc.r2;
      float e = abs(za - zb);
      if (e < best) {
        best = e;
        z = (za * w1 + zb * w2) / (w1 + w2);
      }
    }
  }
  if (!(a.y >= pc.min_amplitude)) z = uintBitsToFloat(0x7fc00000u);
  depth[i] = z;
}
