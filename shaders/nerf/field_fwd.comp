#version 460
// Field forward: per sample, hash encoding -> density MLP -> colour MLP.
// Bindings and shapes: nerf_interface.h (FieldPush). SAVE stores the
// activation rows for the backward pass; DENSITY writes sigma only.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"
#include "nerf/nerf_common.glsl"

layout(local_size_x = PX_NERF_FIELD_WG) in;
layout(constant_id = PX_NERF_SPEC_SAVE) const uint SAVE = 0;
layout(constant_id = PX_NERF_SPEC_DENSITY) const uint DENSITY = 0;
layout(constant_id = PX_NERF_SPEC_HALF) const uint HALF = 0;
layout(push_constant) uniform Push { FieldPush pc; };
// params as vec2: one hash entry (F = 2) per load.
layout(binding = 1, std430) readonly buffer ParamsB { vec2 P2[]; };
layout(binding = 2, std430) readonly buffer SamplesB { vec4 smp[]; };  // [cap] 2 x vec4
layout(binding = 3, std430) writeonly buffer OutB { float outv[]; };
layout(binding = 4, std430) writeonly buffer EncB { vec4 a_enc[]; };
layout(binding = 5, std430) writeonly buffer HdB { vec4 a_hd[]; };
layout(binding = 6, std430) writeonly buffer CinB { vec4 a_cin[]; };
layout(binding = 7, std430) writeonly buffer Hc1B { vec4 a_hc1[]; };
layout(binding = 8, std430) writeonly buffer Hc2B { vec4 a_hc2[]; };
// The grid's fp16 copy (HALF): both features of an entry in one 32-bit load.
layout(binding = 9, std430) readonly buffer HalfB { uint H2[]; };

void px_encode(vec3 p, out vec4 enc[8]) {
  vec3 x = px_grid_coord(p);
  [[unroll]] for (uint l2 = 0; l2 < 8; ++l2) {
    vec4 acc;
    [[unroll]] for (uint h = 0; h < 2; ++h) {
      uint e[8];
      float wt[8];
      px_level_corners(l2 * 2 + h, x, e, wt);
      vec2 f = vec2(0.0);
      [[unroll]] for (uint k = 0; k < 8; ++k) f += wt[k] * (HALF != 0 ? unpackHalf2x16(H2[e[k]]) : P2[e[k]]);
      if (h == 0) acc.xy = f;
      else acc.zw = f;
    }
    enc[l2] = acc;
  }
}

PX_MATVEC(px_mv_8_16, 8, 16)    // 32 -> 64
PX_MATVEC(px_mv_16_4, 16, 4)    // 64 -> 16
PX_MATVEC(px_mv_16_16, 16, 16)  // 64 -> 64
PX_MATVEC(px_mv_16_1, 16, 1)    // 64 -> 4

void main() {
  uint i = px_group_index() * PX_NERF_FIELD_WG + gl_LocalInvocationID.x;
  uint n = px_is_null(pc.count) ? pc.n : min(PxU32(pc.count).v[0], pc.n);
  // No early return (see nerf_common.glsl): dead lanes evaluate sample 0.
  bool live = i < n;
  uint si = live ? i : 0u;
  vec3 pos = smp[2 * si].xyz;
  vec3 dir = smp[2 * si + 1].xyz;

  vec4 enc[8];
  px_encode(pos, enc);
  vec4 hd[16];
  px_mv_8_16(PX_NERF_WD1 / 4, enc, hd);
  [[unroll]] for (uint k = 0; k < 16; ++k) hd[k] = max(hd[k], vec4(0.0));
  vec4 dout[4];
  px_mv_16_4(PX_NERF_WD2 / 4, hd, dout);
  if (DENSITY != 0) {
    if (live) outv[i] = exp(min(dout[0].x, 15.0));
    return;
  }
  vec4 sh[4];
  px_sh4(dir, sh);
  vec4 cin[8] = vec4[8](dout[0], dout[1], dout[2], dout[3], sh[0], sh[1], sh[2], sh[3]);
  vec4 hc1[16];
  px_mv_8_16(PX_NERF_WC1 / 4, cin, hc1);
  [[unroll]] for (uint k = 0; k < 16; ++k) hc1[k] = max(hc1[k], vec4(0.0));
  vec4 hc2[16];
  px_mv_16_16(PX_NERF_WC2 / 4, hc1, hc2);
  [[unroll]] for (uint k = 0; k < 16; ++k) hc2[k] = max(hc2[k], vec4(0.0));
  vec4 co[1];
  px_mv_16_1(PX_NERF_WC3 / 4, hc2, co);
  if (!live) return;  // only stores follow
  outv[4 * i] = dout[0].x;
  outv[4 * i + 1] = co[0].x;
  outv[4 * i + 2] = co[0].y;
  outv[4 * i + 3] = co[0].z;
  if (SAVE != 0) {
    [[unroll]] for (uint k = 0; k < 8; ++k) {
      a_enc[i * 8 + k] = enc[k];
      a_cin[i * 8 + k] = cin[k];
    }
    [[unroll]] for (uint k = 0; k < 16; ++k) {
      a_hd[i * 16 + k] = hd[k];
      a_hc1[i * 16 + k] = hc1[k];
      a_hc2[i * 16 + k] = hc2[k];
    }
  }
}
