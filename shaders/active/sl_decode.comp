#version 460
// N-step phase + Gray-code decode, then depth by triangulation and/or height
// against a reference plane, one pixel per thread (see active/structured_light.h).
// The buffers hold one chunk of rows starting at image pixel pc.first.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "active/active_interface.h"

layout(local_size_x = PX_ACTIVE_WG) in;
layout(push_constant) uniform Push { SlDecodePush pc; };
layout(binding = 0, std430) readonly buffer Cap { float cap[]; };
layout(binding = 1, std430) writeonly buffer Phase { vec4 phase[]; };
layout(binding = 2, std430) readonly buffer Ref { float ref[]; };
layout(binding = 3, std430) writeonly buffer Geo { vec2 geo[]; };
layout(binding = 4, std430) readonly buffer Params { float prm[]; };

const float PI = 3.14159265358979;
#define NAN uintBitsToFloat(0x7fc00000u)

// As geometry::Distortion::undistort's fixed-point iteration (no Newton polish).
vec2 undistort(vec2 xd) {
  float k1 = prm[PX_SL_DIST], k2 = prm[PX_SL_DIST + 1], p1 = prm[PX_SL_DIST + 2], p2 = prm[PX_SL_DIST + 3];
  float k3 = prm[PX_SL_DIST + 4], k4 = prm[PX_SL_DIST + 5], k5 = prm[PX_SL_DIST + 6], k6 = prm[PX_SL_DIST + 7];
  vec2 x = xd;
  for (int it = 0; it < 20; ++it) {
    float r2 = dot(x, x), r4 = r2 * r2, r6 = r4 * r2;
    float rad = (1.0 + k4 * r2 + k5 * r4 + k6 * r6) / (1.0 + k1 * r2 + k2 * r4 + k3 * r6);
    vec2 tang = vec2(2.0 * p1 * x.x * x.y + p2 * (r2 + 2.0 * x.x * x.x), p1 * (r2 + 2.0 * x.y * x.y) + 2.0 * p2 * x.x * x.y);
    x = (xd - tang) * rad;
  }
  return x;
}

// Undistorted normalised projector x on the line y = y0 + m (x - x0) whose
// distorted x is xd (Newton, analytic derivative; as
// active::triangulate_column). NaN when it does not converge.
float projector_undistort_x(float xd, float x0, float y0, float m) {
  float k1 = prm[PX_SL_PDIST], k2 = prm[PX_SL_PDIST + 1], p1 = prm[PX_SL_PDIST + 2], p2 = prm[PX_SL_PDIST + 3];
  float k3 = prm[PX_SL_PDIST + 4], k4 = prm[PX_SL_PDIST + 5], k5 = prm[PX_SL_PDIST + 6], k6 = prm[PX_SL_PDIST + 7];
  float x = xd, g = 0.0;
  for (int it = 0; it < 12; ++it) {
    float y = y0 + (x - x0) * m;
    float r2 = x * x + y * y, r4 = r2 * r2;
    float num = 1.0 + k1 * r2 + k2 * r4 + k3 * r4 * r2, den = 1.0 + k4 * r2 + k5 * r4 + k6 * r4 * r2;
    float rad = num / den;
    g = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd;
    float dr2 = 2.0 * x + 2.0 * y * m;
    float drad = ((k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4) * den - num * (k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4)) / (den * den);
    float dg = rad + x * drad * dr2 + 2.0 * p1 * (y + x * m) + p2 * (dr2 + 4.0 * x);
    if (!(abs(dg) > 1e-12)) return NAN;
    x -= g / dg;
  }
  return abs(g) < 1e-5 ? x : NAN;
}

// Camera ray of pixel (x, y) against projector column `col`: its plane, or
// with projector distortion the plane through the column's point on the
// ray's epipolar line.
float triangulate(uint x, uint y, float col) {
  vec2 xn = undistort((vec2(x, y) - vec2(prm[PX_SL_CAM + 2], prm[PX_SL_CAM + 3])) /
                      vec2(prm[PX_SL_CAM], prm[PX_SL_CAM + 1]));
  vec3 d = vec3(xn, 1.0);
  float a = (col - prm[PX_SL_PROJ + 1]) / prm[PX_SL_PROJ];
  vec3 r0 = vec3(prm[PX_SL_R], prm[PX_SL_R + 1], prm[PX_SL_R + 2]);
  vec3 r1 = vec3(prm[PX_SL_R + 3], prm[PX_SL_R + 4], prm[PX_SL_R + 5]);
  vec3 r2 = vec3(prm[PX_SL_R + 6], prm[PX_SL_R + 7], prm[PX_SL_R + 8]);
  vec3 T = vec3(prm[PX_SL_T], prm[PX_SL_T + 1], prm[PX_SL_T + 2]);
  bool dist = false;
  for (int k = 0; k < 8; ++k) dist = dist || prm[PX_SL_PDIST + k] != 0.0;
  if (dist) {
    vec3 rd = vec3(dot(r0, d), dot(r1, d), dot(r2, d));
    if (!(rd.z > 0.0)) return NAN;
    vec2 v = rd.xy / rd.z, w = rd.z * T.xy - T.z * rd.xy;
    if (!(abs(w.x) > 1e-12 * length(w))) return NAN;
    a = projector_undistort_x(a, v.x, v.y, w.y / w.x);
    if (isnan(a)) return NAN;
  }
  // n = (1, 0, -a) in projector coordinates: n . (R d) = (R0 - a R2) . d.
  float den = dot(r0 - a * r2, d);
  if (abs(den) < 1e-12) return NAN;
  float t = -(T.x - a * T.z) / den;
  return t > 0.0 ? t : NAN;
}

void main() {
  uint i = px_group_index() * PX_ACTIVE_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  uint base = i * (pc.steps + pc.bits);
  float C = 0.0, S = 0.0, A = 0.0;
  for (uint k = 0; k < pc.steps; ++k) {
    float v = cap[base + k];
    float d = 2.0 * PI * float(k) / float(pc.steps);
    C += v * cos(d);
    S += v * sin(d);
    A += v;
  }
  float phi = atan(-S, C);
  if (phi < 0.0) phi += 2.0 * PI;
  float B = 2.0 / float(pc.steps) * length(vec2(C, S));
  A /= float(pc.steps);
  float un = phi;
  if (B < pc.min_modulation) {
    un = NAN;
  } else if (pc.bits > 0) {
    uint g = 0;
    for (uint b = 0; b < pc.bits; ++b) g = (g << 1) | (cap[base + pc.steps + b] > A ? 1u : 0u);
    uint half_ = g;
    for (uint s = g >> 1; s != 0u; s >>= 1) half_ ^= s;
    float coarse = PI * (float(half_) + 0.5);
    un = phi + 2.0 * PI * round((coarse - phi) / (2.0 * PI));
  }
  phase[i] = vec4(phi, un, B, A);
  if (pc.flags == 0u) return;
  vec2 out_ = vec2(NAN);
  if (!isnan(un)) {
    if ((pc.flags & PX_SL_DEPTH) != 0u) {
      uint p = pc.first + i;
      out_.x = triangulate(p % pc.width, p / pc.width, un * pc.period / (2.0 * PI));
    }
    float dphi = un - ref[i];
    if ((pc.flags & PX_SL_HEIGHT) != 0u && !isnan(dphi) && !isinf(dphi)) {
      float den = dphi - 2.0 * PI * prm[PX_SL_PLANE + 2] * prm[PX_SL_PLANE + 1];
      if (abs(den) > 1e-12) out_.y = prm[PX_SL_PLANE] * dphi / den;
    }
  }
  geo[i] = out_;
}
