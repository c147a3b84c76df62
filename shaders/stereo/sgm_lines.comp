#version 460
// SGM aggregation, lane-per-line variant (same recurrence and result as
// sgm.comp): a workgroup is one subgroup of SG lanes and SG adjacent lines;
// each lane sweeps its own line forward then backward with all DP
// disparities in registers. No cross-lane traffic at all, and wide memory
// access: costs as 16 bytes (16 disparities), sums as 16 bytes (8), each
// moved as two 64-bit components (common/px_wide.glsl). Lanes whose
// line has ended (or that have no line) read and write a dummy pixel at
// index W*H.
// The first dispatch's forward sweep stores without reading the sums; the
// last dispatch's backward sweep adds its L to the sums in registers and
// runs the winner-takes-all there (stereo/wta_select.glsl) instead of
// storing: on lavapipe each 32-bit word moved costs ~15 instructions per
// lane, and this saves a whole volume write plus the WTA's read.
//
// Bindings: none; push block StereoSgmPush (device addresses).
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "common/px_wide.glsl"
#include "stereo/stereo_interface.h"
#include "stereo/wta_select.glsl"

layout(local_size_x_id = PX_SPEC_STEREO_SG) in;
layout(constant_id = PX_SPEC_STEREO_KD) const uint DP = 64;  // padded disparities, multiple of 16
layout(constant_id = PX_SPEC_STEREO_FIRST) const bool FIRST = false;
layout(constant_id = PX_SPEC_STEREO_LAST) const bool LAST = false;
layout(push_constant) uniform Push { StereoSgmPush pc; };


const uint BIG = 1u << 24;
const uint RMW = 0u, STORE = 1u, SELECT = 2u;  // what a sweep does with the sums

// uint16 k of a packed uvec4 array (a macro: spec-constant-sized arrays
// passed to functions make invalid SPIR-V after specialization).
#define HALF16(t, k) ((t[(k) / 8u][((k) >> 1) & 3u] >> (16u * ((k) & 1u))) & 0xffffu)

void sweep(int x0, int y0, int sx, int sy, int n, int nmax, uint mode) {
  const int W = int(pc.width);
  const uint dummy = pc.width * pc.height;
  PxU32 gray = PxU32(pc.gray_l);
  PxU64x2 cost4 = PxU64x2(pc.cost), sum4 = PxU64x2(pc.sum);
  uint L[DP];
  [[unroll]] for (uint k = 0; k < DP; ++k) L[k] = BIG;
  uint minp = 0, prevI = 0;
  for (int s = 0; s < nmax; ++s) {
    int x = x0 + s * sx, y = y0 + s * sy;
    uint pix = s < n ? uint(y * W + x) : dummy;
    uint I = gray.v[pix];
    uint p2a = pc.p2;
    if (pc.adaptive != 0u && s > 0) p2a = max(pc.p1, pc.p2 / (uint(abs(int(I) - int(prevI))) + 1u));
    prevI = I;
    uint cbase = (pix * DP) >> 4;
    uvec4 cw = uvec4(0);
    uint prev = BIG, mn = BIG;
    [[unroll]] for (uint k = 0; k < DP; ++k) {
      if ((k & 15u) == 0u) cw = px_ld16(cost4, cbase + (k >> 4));
      uint c = (cw[(k >> 2) & 3u] >> (8u * (k & 3u))) & 255u;
      uint old = L[k];
      uint rp = k + 1u < DP ? L[k + 1u] : BIG;
      uint agg = s == 0 ? c : c + min(min(old, min(prev, rp) + pc.p1), minp + p2a) - minp;
      L[k] = k < pc.ndisp ? agg : BIG;
      prev = old;
      mn = min(mn, L[k]);
    }
    minp = mn;
    uint sbase = (pix * DP) >> 3;
    uvec4 tot[DP / 8u];
    [[unroll]] for (uint q = 0; q < DP / 8u; ++q) {
      uvec4 w;
      [[unroll]] for (uint j = 0; j < 4u; ++j) {
        uint k = q * 8u + 2u * j;
        w[j] = (k < pc.ndisp ? L[k] : 0u) | ((k + 1u < pc.ndisp ? L[k + 1u] : 0u) << 16);
      }
      if (mode == STORE) px_st16(sum4, sbase + q, w);
      else if (mode == RMW) px_st16(sum4, sbase + q, px_ld16(sum4, sbase + q) + w);
      else tot[q] = px_ld16(sum4, sbase + q) + w;
    }
    if (mode == SELECT) {
      Wta t = wta_init();
      [[unroll]] for (uint k = 0; k < DP; ++k) wta_best(t, k, HALF16(tot, k), pc.ndisp);
      [[unroll]] for (uint k = 0; k < DP; ++k) wta_second(t, k, HALF16(tot, k), pc.ndisp);
      if (s < n) wta_write(t, pix, pc.width, pc.ndisp, pc.min_disp, pc.uniqueness, pc.subpixel, pc.disp, pc.conf, pc.disp_r);
    }
  }
}

int steps(int p, int dp, int size) {
  if (dp > 0) return (size - 1 - p) / dp + 1;
  if (dp < 0) return p / (-dp) + 1;
  return 1 << 30;
}

void main() {
  uint line = px_group_index() * gl_SubgroupSize + gl_SubgroupInvocationID;
  const int W = int(pc.width), H = int(pc.height);
  const int dx = pc.dx, dy = pc.dy, adx = abs(dx), ady = abs(dy);
  // Line starts as in sgm.comp.
  int x0 = 0, y0 = 0, n = 0;
  if (line < pc.lines) {
    int na = H * min(adx, W);
    if (int(line) < na) {
      int col = int(line) / H;
      y0 = int(line) % H;
      x0 = dx > 0 ? col : W - 1 - col;
    } else {
      int j = int(line) - na, wb = W - adx;
      int row = j / wb, xi = j % wb;
      y0 = dy > 0 ? row : H - 1 - row;
      x0 = dx > 0 ? adx + xi : xi;
    }
    n = min(steps(x0, dx, W), steps(y0, dy, H));
  }
  int nmax = subgroupMax(n);
  sweep(x0, y0, dx, dy, n, nmax, FIRST ? STORE : RMW);
  sweep(x0 + max(n - 1, 0) * dx, y0 + max(n - 1, 0) * dy, -dx, -dy, n, nmax, LAST ? SELECT : RMW);
}
