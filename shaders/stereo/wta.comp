#version 460
// Winner-takes-all over the aggregated costs (or raw costs for BM), one
// invocation per pixel, reading the pixel's DP costs once into registers.
// DP is a specialization constant, so every index is static: on lavapipe
// registers are nearly free and each loaded word costs ~15 instructions per
// lane. The selection itself is stereo/wta_select.glsl. SGM normally fuses
// this into its last sweep (stereo/sgm_lines); this kernel serves block
// matching and runs that keep the sum volume.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "common/px_wide.glsl"
#include "stereo/stereo_interface.h"
#include "stereo/wta_select.glsl"

layout(local_size_x = PX_STEREO_WTA_WG) in;
layout(push_constant) uniform Push { StereoWtaPush pc; };
// 0: uint16 SGM sums; 1: the uint8 cost volume itself (block matching).
layout(constant_id = PX_SPEC_STEREO_VOL8) const uint VOL8 = 0;
layout(constant_id = PX_SPEC_STEREO_KD) const uint DP = 64;  // padded disparities (pc.dpad), multiple of 16

const uint PER = VOL8 != 0u ? 16u : 8u;  // costs per uvec4
const uint NW = DP / PER;

// Cost k of the packed registers (a macro: spec-constant-sized arrays passed
// to functions make invalid SPIR-V after specialization).
#define COST_AT(w, k)                                                          \
  (VOL8 != 0u ? (w[(k) / 16u][((k) >> 2) & 3u] >> (8u * ((k) & 3u))) & 255u \
              : (w[(k) / 8u][((k) >> 1) & 3u] >> (16u * ((k) & 1u))) & 0xffffu)

void main() {
  uint pix = px_group_index() * PX_STEREO_WTA_WG + gl_LocalInvocationID.x;
  if (pix >= pc.width * pc.height) return;
  PxU64x2 s4 = PxU64x2(pc.sum);
  uvec4 w[NW];
  [[unroll]] for (uint c = 0; c < NW; ++c) w[c] = px_ld16(s4, pix * NW + c);
  Wta t = wta_init();
  [[unroll]] for (uint k = 0; k < DP; ++k) wta_best(t, k, COST_AT(w, k), pc.ndisp);
  [[unroll]] for (uint k = 0; k < DP; ++k) wta_second(t, k, COST_AT(w, k), pc.ndisp);
  wta_write(t, pix, pc.width, pc.ndisp, pc.min_disp, pc.uniqueness, pc.subpixel, pc.disp, pc.conf, pc.disp_r);
}
