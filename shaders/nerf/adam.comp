#version 460
// Adam over the NeRF parameters [n] = [grid | MLP]. Grid gradients are float
// or int64 fixed point (DET) times grid_scale; MLP gradients are float plus
// l2 * weight. Grid entries with a zero gradient are left untouched (their
// moments too), as hash-table entries no sample reached, and each grid float
// is debiased by its own step count, as tiny-cuda-nn's Adam: an entry few
// samples reach has taken few steps, whatever the global step. With EMA, the
// inference weights ema [n] follow every parameter (NerfAdamPush).
//   params [n] float, mv [n] vec2 (m, v), grad_grid [grid_floats] float|int64,
//   grad_mlp [n - grid_floats], steps [grid_floats] u16
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_ADAM_WG) in;
layout(constant_id = PX_NERF_SPEC_DET) const uint DET = 0;
layout(constant_id = PX_NERF_SPEC_EMA) const uint EMA = 0;
layout(constant_id = PX_NERF_SPEC_HALF) const uint HALF = 0;
layout(push_constant) uniform Push { NerfAdamPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxI64 { int64_t v[]; };

layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxI64x2 { i64vec2 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxU32x2 { uvec2 v[]; };

// Four parameters per thread (n and grid_floats are multiples of 4): llvmpipe
// runs every load/store as a loop over the lanes, masked-off lanes included,
// so vec4 accesses cut the loops per parameter from 5 to under 2.
void main() {
  uint q = px_group_index() * PX_NERF_ADAM_WG + gl_LocalInvocationID.x;
  if (4u * q >= pc.n) return;
  bool grid_part = 4u * q < pc.grid_floats;
  vec4 g;
  // The gradient first: groups of four untouched grid entries skip the rest
  // (all but the EMA, which follows every weight every step).
  if (grid_part) {
    if (DET != 0) {
      PxI64x2 G = PxI64x2(pc.grad_grid);
      g = vec4(vec2(G.v[2 * q]), vec2(G.v[2 * q + 1]));
    } else {
      g = PxVec4(pc.grad_grid).v[q];
    }
    if (EMA == 0 && g == vec4(0.0)) return;
    g *= pc.grid_scale;
  }
  PxVec4 P = PxVec4(pc.params), MV = PxVec4(pc.mv);
  vec4 p = P.v[q];
  if (!grid_part) g = PxVec4(pc.grad_mlp).v[q - pc.grid_floats / 4u] + pc.l2 * p;
  // Entries with a zero grid gradient keep their parameter and moments.
  bvec4 touched = grid_part ? notEqual(g, vec4(0.0)) : bvec4(true);
  if (any(touched)) {
    // (m, v) interleaved: parameters 4q, 4q+1 in the first vec4, 4q+2, 4q+3 in the second.
    vec4 a = MV.v[2 * q], b = MV.v[2 * q + 1];
    vec4 m = vec4(a.x, a.z, b.x, b.z), v = vec4(a.y, a.w, b.y, b.w);
    m = mix(m, mix(g, m, pc.beta1), touched);
    v = mix(v, mix(g * g, v, pc.beta2), touched);
    MV.v[2 * q] = vec4(m.x, v.x, m.y, v.y);
    MV.v[2 * q + 1] = vec4(m.z, v.z, m.w, v.w);
    vec4 c1 = vec4(pc.c1), c2 = vec4(pc.c2);
    if (grid_part) {
      PxU32x2 K = PxU32x2(pc.steps);
      uvec2 kk = K.v[q];
      uvec4 k = min(uvec4(kk.x & 0xffffu, kk.x >> 16, kk.y & 0xffffu, kk.y >> 16) + uvec4(touched), uvec4(65535u));
      K.v[q] = uvec2(k.x | (k.y << 16), k.z | (k.w << 16));
      vec4 kf = max(vec4(k), vec4(1.0));  // untouched lanes: any finite value (not selected below)
      c1 = 1.0 / (1.0 - pow(vec4(pc.beta1), kf));
      c2 = 1.0 / (1.0 - pow(vec4(pc.beta2), kf));
    }
    p = mix(p, p - pc.lr * (m * c1) / (sqrt(v * c2) + pc.eps), touched);
    P.v[q] = p;
    // Two grid entries: their fp16 copy follows (untouched groups keep theirs).
    if (HALF != 0 && grid_part) PxU32x2(pc.half_grid).v[q] = uvec2(packHalf2x16(p.xy), packHalf2x16(p.zw));
  }
  if (EMA != 0) {
    PxVec4 E = PxVec4(pc.ema);
    E.v[q] = (E.v[q] * pc.ema_a + p * pc.ema_b) * pc.ema_c;
  }
}
