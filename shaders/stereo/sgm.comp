#version 460
// SGM aggregation of the two opposite paths +r and -r (Hirschmueller 2008):
//   L_r(p,d) = C(p,d) + min(L_r(p-r,d), L_r(p-r,d+-1) + P1, min_k L_r(p-r,k) + P2')
//              - min_k L_r(p-r,k),         P2' = max(P1, P2 / (|I(p) - I(p-r)| + 1))
// A workgroup is one subgroup and one line of pixels along r. It sweeps the
// line forward, then backward, adding L into the uint16 sum volume (two
// disparities per word, one 32-bit add). Lane l holds disparities
// l*KD .. l*KD+KD-1 in registers; neighbours across lanes come by subgroup
// shuffles, the minimum by subgroupMin: no shared memory, no barriers.
// Matching costs come from the uint8 cost volume (stereo/cost), KD/4 words
// per lane and step.
//
// Bindings: none; push block StereoSgmPush (device addresses).
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_shuffle_relative : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "common/px_wide.glsl"
#include "stereo/stereo_interface.h"

layout(local_size_x_id = PX_SPEC_STEREO_SG) in;
layout(constant_id = PX_SPEC_STEREO_KD) const uint KD = 8;
layout(constant_id = PX_SPEC_STEREO_COST) const uint COST = PX_STEREO_COST_CENSUS;
layout(constant_id = PX_SPEC_STEREO_FIRST) const bool FIRST = false;
layout(push_constant) uniform Push { StereoSgmPush pc; };

const uint BIG = 1u << 24;

void sweep(int x0, int y0, int sx, int sy, int n, bool init) {
  const uint lane = gl_SubgroupInvocationID;
  const uint SG = gl_SubgroupSize;
  const int W = int(pc.width);
  const uint Dp = SG * KD;
  PxU32 gray = PxU32(pc.gray_l);
  PxU64x2 sum4 = PxU64x2(pc.sum);
  PxU64 cost2 = PxU64(pc.cost);
  uint Lp[KD], Lc[KD];
  [[unroll]] for (uint k = 0; k < KD; ++k) Lp[k] = BIG;
  uint minp = 0, prevI = 0;
  for (int s = 0; s < n; ++s) {
    int x = x0 + s * sx, y = y0 + s * sy;
    uint pix = uint(y * W + x);
    uint cbase = (pix * Dp + lane * KD) >> 3;
    uvec2 cw = uvec2(0);
    uint I = gray.v[pix];
    uint p2a = pc.p2;
    if (pc.adaptive != 0u && s > 0) p2a = max(pc.p1, pc.p2 / (uint(abs(int(I) - int(prevI))) + 1u));
    prevI = I;
    uint left = subgroupShuffleUp(Lp[KD - 1], 1);
    uint right = subgroupShuffleDown(Lp[0], 1);
    if (lane == 0u) left = BIG;
    if (lane == SG - 1u) right = BIG;
    uint mn = BIG;
    [[unroll]] for (uint k = 0; k < KD; ++k) {
      // Branch-free on purpose: llvmpipe turns loads under divergent control
      // flow into per-lane loops.
      uint kk = lane * KD + k;
      if ((k & 7u) == 0u) cw = px_ld8(cost2, cbase + (k >> 3));
      uint c = (cw[(k >> 2) & 1u] >> (8u * (k & 3u))) & 255u;
      uint lm = k == 0u ? left : Lp[k - 1];
      uint rp = k == KD - 1u ? right : Lp[k + 1];
      uint agg = s == 0 ? c : c + min(min(Lp[k], min(lm, rp) + pc.p1), minp + p2a) - minp;
      Lc[k] = kk < pc.ndisp ? agg : BIG;
      mn = min(mn, Lc[k]);
    }
    minp = subgroupMin(mn);
    // Read-modify-write (store only in the first sweep: `init` is a
    // constant), unconditional (no divergent stores), 4 words at a time.
    uint base = (pix * Dp + lane * KD) >> 3;
    [[unroll]] for (uint k = 0; k < KD; k += 8) {
      uvec4 w;
      [[unroll]] for (uint j = 0; j < 4u; ++j) {
        uint kk = lane * KD + k + 2u * j;
        w[j] = (kk < pc.ndisp ? Lc[k + 2u * j] : 0u) | ((kk + 1u < pc.ndisp ? Lc[k + 2u * j + 1u] : 0u) << 16);
      }
      uint idx = base + (k >> 3);
      px_st16(sum4, idx, init ? w : px_ld16(sum4, idx) + w);
    }
    [[unroll]] for (uint k = 0; k < KD; ++k) Lp[k] = Lc[k];
  }
}

int steps(int p, int dp, int size) {
  if (dp > 0) return (size - 1 - p) / dp + 1;
  if (dp < 0) return p / (-dp) + 1;
  return 1 << 30;
}

void main() {
  uint line = px_group_index();
  if (line >= pc.lines) return;
  const int W = int(pc.width), H = int(pc.height);
  const int dx = pc.dx, dy = pc.dy, adx = abs(dx), ady = abs(dy);
  // Line starts: pixels p with p - r outside the image. Set A: the first |dx|
  // columns (last, for dx < 0), every row; set B: the other columns, in the
  // first |dy| rows (dy >= 0 for every forward direction).
  int x0, y0;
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
  int n = min(steps(x0, dx, W), steps(y0, dy, H));
  sweep(x0, y0, dx, dy, n, FIRST);
  sweep(x0 + (n - 1) * dx, y0 + (n - 1) * dy, -dx, -dy, n, false);
}
