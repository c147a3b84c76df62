#version 460
// Field forward: per sample, hash encoding -> density MLP -> colour MLP.
//   samples [n] 2 x vec4 (pos grid space, dt), (dir, t)
//   out     [n] vec4 (log density, rgb logits); DENSITY: [n] float sigma
//   acts    SAVE: rows of enc/hd/cin/hc1/hc2 for the backward pass
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"
#include "nerf/nerf_common.glsl"

layout(local_size_x = PX_NERF_FIELD_WG) in;
layout(constant_id = PX_NERF_SPEC_SAVE) const uint SAVE = 0;
layout(constant_id = PX_NERF_SPEC_DENSITY) const uint DENSITY = 0;
layout(push_constant) uniform Push { FieldPush pc; };


void main() {
  uint i = px_group_index() * PX_NERF_FIELD_WG + gl_LocalInvocationID.x;
  uint n = px_is_null(pc.count) ? pc.n : min(PxU32(pc.count).v[0], pc.n);
  if (i >= n) return;
  PxVec4 smp = PxVec4(pc.samples);
  vec3 pos = smp.v[2 * i].xyz;
  vec3 dir = smp.v[2 * i + 1].xyz;
  uint wb = pc.grid_floats / 4;

  vec4 enc[8];
  px_encode(pos, enc);
  vec4 hd[16];
  px_mv_8_16(wb + PX_NERF_WD1 / 4, enc, hd);
  [[dont_unroll]] for (uint k = 0; k < 16; ++k) hd[k] = max(hd[k], vec4(0.0));
  vec4 dout[4];
  px_mv_16_4(wb + PX_NERF_WD2 / 4, hd, dout);
  if (DENSITY != 0) {
    PxF32(pc.dst).v[i] = exp(min(dout[0].x, 15.0));
    return;
  }
  vec4 sh[4];
  px_sh4(dir, sh);
  vec4 cin[8] = vec4[8](dout[0], dout[1], dout[2], dout[3], sh[0], sh[1], sh[2], sh[3]);
  vec4 hc1[16];
  px_mv_8_16(wb + PX_NERF_WC1 / 4, cin, hc1);
  [[dont_unroll]] for (uint k = 0; k < 16; ++k) hc1[k] = max(hc1[k], vec4(0.0));
  vec4 hc2[16];
  px_mv_16_16(wb + PX_NERF_WC2 / 4, hc1, hc2);
  [[dont_unroll]] for (uint k = 0; k < 16; ++k) hc2[k] = max(hc2[k], vec4(0.0));
  vec4 co[1];
  px_mv_16_1(wb + PX_NERF_WC3 / 4, hc2, co);
  PxVec4(pc.dst).v[i] = vec4(dout[0].x, co[0].xyz);
  if (SAVE != 0) {
    NerfActs a = NerfActsRef(pc.acts).a;
    PxVec4 e = PxVec4(a.enc), c = PxVec4(a.cin);
    [[dont_unroll]] for (uint k = 0; k < 8; ++k) {
      e.v[i * 8 + k] = enc[k];
      c.v[i * 8 + k] = cin[k];
    }
    PxVec4 b0 = PxVec4(a.hd), b1 = PxVec4(a.hc1), b2 = PxVec4(a.hc2);
    [[dont_unroll]] for (uint k = 0; k < 16; ++k) {
      b0.v[i * 16 + k] = hd[k];
      b1.v[i * 16 + k] = hc1[k];
      b2.v[i * 16 + k] = hc2[k];
    }
  }
}
