#version 460
// Adam over the NeRF parameters [n] = [grid | MLP]. Grid gradients are float
// or int64 fixed point (DET) times grid_scale; MLP gradients are float plus
// l2 * weight. Grid entries with a zero gradient are left untouched (their
// moments too), as hash-table entries no sample reached.
//   params [n] float, mv [n] vec2 (m, v), grad_grid [grid_floats] float|int64,
//   grad_mlp [n - grid_floats]
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"

layout(local_size_x = PX_NERF_ADAM_WG) in;
layout(constant_id = PX_NERF_SPEC_DET) const uint DET = 0;
layout(push_constant) uniform Push { AdamPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxI64 { int64_t v[]; };

layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxVec2 { vec2 v[]; };

void main() {
  uint i = px_group_index() * PX_NERF_ADAM_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  PxF32 P = PxF32(pc.params);
  float g;
  // The gradient first: untouched grid entries skip the other loads.
  if (i < pc.grid_floats) {
    g = DET != 0 ? float(PxI64(pc.grad_grid).v[i]) : PxF32(pc.grad_grid).v[i];
    if (g == 0.0) return;
    g *= pc.grid_scale;
  }
  float p = P.v[i];
  if (i >= pc.grid_floats) g = PxF32(pc.grad_mlp).v[i - pc.grid_floats] + pc.l2 * p;
  vec2 mv = PxVec2(pc.mv).v[i];
  mv = mix(vec2(g, g * g), mv, vec2(pc.beta1, pc.beta2));
  PxVec2(pc.mv).v[i] = mv;
  P.v[i] = p - pc.lr * (mv.x * pc.c1) / (sqrt(mv.y * pc.c2) + pc.eps);
}
