// Field backward (included by field_bwd*.comp with PX_GRAD_MODE set):
// per sample, deltas through the colour and density MLPs (stored for the
// weight-gradient pass), then the encoding gradient scattered into the grid.
// Bindings and shapes: nerf_interface.h (FieldBwdPush);
//   grid_grad [2 * n_entries] float (modes 0, 1) or int64 (mode 2), by address.
// PX_GRAD_MODE: 0 float CAS loop, 1 float atomicAdd, 2 int64 fixed point.
#include "common/px.glsl"
#include "nerf/nerf_interface.h"
#include "nerf/nerf_common.glsl"

layout(local_size_x = PX_NERF_FIELD_WG) in;
layout(push_constant) uniform Push { FieldBwdPush pc; };
layout(binding = 1, std430) readonly buffer SamplesB { vec4 smp[]; };  // [cap] 2 x vec4
layout(binding = 2, std430) readonly buffer DrawB { vec4 d_raw[]; };
layout(binding = 3, std430) readonly buffer HdB { vec4 a_hd[]; };
layout(binding = 4, std430) readonly buffer Hc1B { vec4 a_hc1[]; };
layout(binding = 5, std430) readonly buffer Hc2B { vec4 a_hc2[]; };
layout(binding = 6, std430) writeonly buffer DHdB { vec4 o_hd[]; };
layout(binding = 7, std430) writeonly buffer DDoutB { vec4 o_dout[]; };
layout(binding = 8, std430) writeonly buffer DHc1B { vec4 o_hc1[]; };
layout(binding = 9, std430) writeonly buffer DHc2B { vec4 o_hc2[]; };
layout(binding = 10, std430) writeonly buffer DOutB { vec4 o_out[]; };

PX_MATVEC_T(px_mvt_16_1, 16, 1)    // d(64) from d_out(4)
PX_MATVEC_T(px_mvt_16_16, 16, 16)  // d(64) from d(64)
PX_MATVEC_T(px_mvt_8_16, 8, 16)    // d(32) from d(64)
PX_MATVEC_T(px_mvt_16_4, 16, 4)    // d(64) from d(16)

#if PX_GRAD_MODE == 2
layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxI64 { int64_t v[]; };
#endif

void grad_add(uint idx, float g) {
  if (g == 0.0) return;
#if PX_GRAD_MODE == 2
  atomicAdd(PxI64(pc.grid_grad).v[idx], int64_t(round(g * float(PX_NERF_FIXED_SCALE))));
#elif PX_GRAD_MODE == 1
  atomicAdd(PxF32(pc.grid_grad).v[idx], g);
#else
  PxU32 b = PxU32(pc.grid_grad);
  uint old = b.v[idx];
  for (uint it = 0; it < 1024u; ++it) {
    uint prev = atomicCompSwap(b.v[idx], old, floatBitsToUint(uintBitsToFloat(old) + g));
    if (prev == old) break;
    old = prev;
  }
#endif
}

#define PX_MASK16(d, act) \
  [[unroll]] for (uint k = 0; k < 16; ++k) d[k] = mix(vec4(0.0), d[k], greaterThan(act[k], vec4(0.0)))

// Weight loads stay outside control flow (nerf_common.glsl); the stores of
// dead lanes sit in `if (live)` blocks, which end before the next layer.
void main() {
  uint i = px_group_index() * PX_NERF_FIELD_WG + gl_LocalInvocationID.x;
  uint n = min(PxU32(pc.count).v[0], pc.cap);
  bool live = i < n;
  uint si = live ? i : 0u;
  vec4 dr = d_raw[si];

  vec4 d_out[1] = vec4[1](vec4(dr.yzw, 0.0));
  vec4 act[16];
  vec4 d64[16];
  px_mvt_16_1(PX_NERF_WC3 / 4, d_out, d64);
  [[unroll]] for (uint k = 0; k < 16; ++k) act[k] = a_hc2[si * 16 + k];
  PX_MASK16(d64, act);
  if (live) {
    o_out[i] = d_out[0];
    [[unroll]] for (uint k = 0; k < 16; ++k) o_hc2[i * 16 + k] = d64[k];
  }

  vec4 d64b[16];
  px_mvt_16_16(PX_NERF_WC2 / 4, d64, d64b);
  [[unroll]] for (uint k = 0; k < 16; ++k) act[k] = a_hc1[si * 16 + k];
  PX_MASK16(d64b, act);
  if (live) {
    [[unroll]] for (uint k = 0; k < 16; ++k) o_hc1[i * 16 + k] = d64b[k];
  }

  vec4 d32[8];
  px_mvt_8_16(PX_NERF_WC1 / 4, d64b, d32);
  vec4 d_dout[4] = vec4[4](d32[0], d32[1], d32[2], d32[3]);
  d_dout[0].x += dr.x;
  if (live) {
    [[unroll]] for (uint k = 0; k < 4; ++k) o_dout[i * 4 + k] = d_dout[k];
  }

  px_mvt_16_4(PX_NERF_WD2 / 4, d_dout, d64);
  [[unroll]] for (uint k = 0; k < 16; ++k) act[k] = a_hd[si * 16 + k];
  PX_MASK16(d64, act);
  if (live) {
    [[unroll]] for (uint k = 0; k < 16; ++k) o_hd[i * 16 + k] = d64[k];
  }

  vec4 d_enc[8];
  px_mvt_8_16(PX_NERF_WD1 / 4, d64, d_enc);

  // Grid scatter: footprints first (uniform geometry loads), then the atomics.
  vec3 x = px_grid_coord(smp[2 * si].xyz);
  [[unroll]] for (uint l = 0; l < PX_NERF_LEVELS; ++l) {
    uint e[8];
    float wt[8];
    px_level_corners(l, x, e, wt);
    vec2 g = (l & 1u) == 0u ? d_enc[l >> 1].xy : d_enc[l >> 1].zw;
    if (live && g != vec2(0.0)) {
      [[unroll]] for (uint k = 0; k < 8; ++k) {
        grad_add(2 * e[k], wt[k] * g.x);
        grad_add(2 * e[k] + 1, wt[k] * g.y);
      }
    }
  }
}
