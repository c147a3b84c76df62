// Backward of rasterize_fwd, one workgroup of exactly one subgroup per tile
// (WG = subgroup size, PPT = 256 / WG pixels per lane, as the forward pass),
// walking each pixel's Gaussians back to front from its last contributor.
// Gaussian data reaches the lanes by subgroupShuffle. As in the forward pass
// the tile is cut into bands of rows and a Gaussian is handed only to the
// bands it reaches (a loop over a ballot: the only skip lavapipe has) that
// still have a pixel it contributed to. Skipping is exact: a Gaussian with
// alpha 0 at a pixel changes none of that pixel's state or sums. Its
// gradient is summed over each band by subgroupAdd, kept by the lane that
// loaded it, and leaves from that lane once per chunk:
//   atomic mode        one global add per component (float atomics, or a
//                      compare-and-swap loop: rasterize_bwd_cas)
//   deterministic mode a plain store into the intersection's own slot; the
//                      projection backward sums the slots in a fixed order.
// No shared memory and no barriers.
//   in : ranges, vals, isect_gid, proj, out_color (alpha), out_last, grad_image [P][4]
//   out: g2d [N][9] (atomic) or g2d_isect [M][9] (deterministic):
//        dL/d mean2d xy, dL/d conic a b c, dL/d opacity, dL/d rgb
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x_id = PX_SPEC_SPLAT_WG) in;
layout(constant_id = PX_SPEC_SPLAT_WG) const uint WG = 32;  // = the subgroup size
layout(constant_id = PX_SPEC_SPLAT_DET) const uint DET = 0;  // a spec constant: lavapipe would run both branches
const uint PPT = PX_SPLAT_TILE_PIXELS / WG;
#include "splat/splat_band.glsl"
layout(push_constant) uniform Push { SplatPush pc; };

void global_add(PxF32 buf, uint i, float v);

// One band of one chunk. Sums over the band's pixels, in factored form
// (constants per Gaussian are applied once, when the chunk's gradients
// leave): g0 = sum dpw * (u, v, dx^2, dx dy), g1 = (sum dpw dy^2, sum dpw,
// sum w dL/dr, sum w dL/dg), g2 = sum w dL/db, with dpw = G dL/dalpha where
// alpha is not clamped. (A macro: the state arrays are spec-constant sized.)
#define PX_BWD_BAND(bd)                                                                                  \
  if (bd < BANDS) {                                                                                      \
    bool hit = mine && hi - 1u - lane < band_end[bd] && band_hits(la.xy, lb.xyz, tau, tx, ty, bd);      \
    uvec4 bits = subgroupBallot(hit);                                                                    \
    [[unroll]] for (uint w = 0; w < WORDS; ++w) {                                                        \
      uint mask = bits[w];                                                                               \
      while (mask != 0u) {                                                                               \
        uint j = 32u * w + uint(findLSB(mask));                                                          \
        mask &= mask - 1u;                                                                               \
        vec4 A = subgroupShuffle(la, j);                                                                 \
        vec3 Q = subgroupShuffle(lb.xyz, j);                                                             \
        vec3 c = subgroupShuffle(lc.xyz, j);                                                             \
        uint i = hi - 1u - j;                                                                            \
        vec4 g0 = vec4(0.), g1 = vec4(0.);                                                               \
        float g2 = 0.;                                                                                   \
        float hx = -0.5 * Q.x, hz = -0.5 * Q.z;                                                          \
        [[unroll]] for (uint kk = 0; kk < PPB; ++kk) {                                                   \
          uint k = bd * PPB + kk;                                                                        \
          vec2 d = A.xy - pf[k];                                                                         \
          float power = d.x * (hx * d.x - Q.y * d.y) + hz * d.y * d.y;                                   \
          float G = exp(power);                                                                          \
          float raw = A.w * G;                                                                           \
          /* A pixel the Gaussian does not reach gets alpha 0: T, w and the   */                         \
          /* colour fold below are then no-ops, so only dpw needs the mask.   */                         \
          bool ok = i < last[k] && power <= 0. && raw >= PX_SPLAT_ALPHA_MIN;                             \
          float alpha = ok ? min(PX_SPLAT_ALPHA_MAX, raw) : 0.;                                          \
          float ia = 1. / (1. - alpha);                                                                  \
          T[k] *= ia;                                                                                    \
          float wt = alpha * T[k];                                                                       \
          g1.zw += wt * dpix[k].xy;                                                                      \
          g2 += wt * dpix[k].z;                                                                          \
          accum[k] += last_alpha[k] * (last_color[k] - accum[k]);                                        \
          last_color[k] = c;                                                                             \
          last_alpha[k] = alpha;                                                                         \
          float dalpha = dot(c - accum[k], dpix[k]) * T[k] - tb[k] * ia;                                 \
          float dpw = ok && raw < PX_SPLAT_ALPHA_MAX ? G * dalpha : 0.;                                  \
          float ex = dpw * d.x, ey = dpw * d.y;                                                          \
          g0 += vec4(dpw * (Q.x * d.x + Q.y * d.y), dpw * (Q.z * d.y + Q.y * d.x), ex * d.x, ex * d.y);  \
          g1.x += ey * d.y;                                                                              \
          g1.y += dpw;                                                                                   \
        }                                                                                                \
        g0 = subgroupAdd(g0);                                                                            \
        g1 = subgroupAdd(g1);                                                                            \
        g2 = subgroupAdd(g2);                                                                            \
        bool own = lane == j;                                                                            \
        s0 += own ? g0 : vec4(0.);                                                                       \
        s1 += own ? g1 : vec4(0.);                                                                       \
        s2 += own ? g2 : 0.;                                                                             \
      }                                                                                                  \
    }                                                                                                    \
  }

void main() {
  uint tile = px_group_index();
  if (tile >= pc.n) return;
  SplatFrame F = PxSplatFrame(pc.frame).f;
  uint lid = gl_LocalInvocationID.x;
  uint tx = tile % F.tiles_x, ty = tile / F.tiles_x;
  PxU32 ranges = PxU32(F.ranges);
  uint start = ranges.v[2 * tile], end = ranges.v[2 * tile + 1];
  PxU32 vals = PxU32(F.vals), gid = PxU32(F.isect_gid);
  vec3 bg = vec3(F.bg[0], F.bg[1], F.bg[2]);

  // Per-pixel state, PPT pixels per thread (pixel lid + k * WG of the tile,
  // as in the forward pass): a pixel outside the image has last = start.
  vec2 pf[PPT];
  uint last[PPT];
  float T[PPT], tb[PPT], last_alpha[PPT];  // tb = T_final * dot(bg, dL/dpixel)
  vec3 dpix[PPT], accum[PPT], last_color[PPT];
  [[unroll]] for (int k = 0; k < PPT; ++k) {
    uint q = lid + uint(k) * WG;
    uvec2 pix = uvec2(tx * PX_SPLAT_TILE + q % PX_SPLAT_TILE, ty * PX_SPLAT_TILE + q / PX_SPLAT_TILE);
    pf[k] = vec2(pix) + 0.5;
    bool inside = pix.x < F.width && pix.y < F.height;
    uint p = inside ? pix.y * F.width + pix.x : 0u;
    last[k] = inside ? PxU32(F.out_last).v[p] : start;
    T[k] = inside ? 1. - PxF32(F.out_color).v[4 * p + 3] : 1.;
    dpix[k] = vec3(0.);
    if (inside) {
      PxF32 gi = PxF32(F.grad_image);
      dpix[k] = vec3(gi.v[4 * p], gi.v[4 * p + 1], gi.v[4 * p + 2]);
    }
    tb[k] = T[k] * dot(bg, dpix[k]);
    accum[k] = vec3(0.);
    last_color[k] = vec3(0.);
    last_alpha[k] = 0.;
  }
  uint lane = gl_SubgroupInvocationID;
  // Per band, the sorted index past its last contributor.
  uint band_end[4] = uint[4](start, start, start, start);
  [[unroll]] for (uint bd = 0; bd < BANDS; ++bd) {
    uint m = start;
    [[unroll]] for (uint kk = 0; kk < PPB; ++kk) m = max(m, last[bd * PPB + kk]);
    band_end[bd] = subgroupMax(m);
  }
  uint hi_end = max(max(band_end[0], band_end[1]), max(band_end[2], band_end[3]));

  // Chunks of WG Gaussians from the back: lane l loads Gaussian hi - 1 - l.
  for (uint hi = hi_end; hi > start; hi -= min(WG, hi - start)) {
    uint cnt = min(WG, hi - start);
    bool mine = lane < cnt;
    vec4 la = vec4(0.), lb = vec4(1., 0., 1., 0.), lc = vec4(0.);
    uint my_p = 0u, my_g = 0u;
    if (mine) {
      my_p = vals.v[hi - 1u - lane];
      my_g = gid.v[my_p];
      uint g = my_g;
      splat_load_blend(F.proj, g, la, lb, lc);
    }
    float tau = splat_tau(la.w);
    vec4 s0 = vec4(0.), s1 = vec4(0.);  // this lane's Gaussian, summed over the bands
    float s2 = 0.;
    PX_BWD_BAND(0u)
    PX_BWD_BAND(1u)
    PX_BWD_BAND(2u)
    PX_BWD_BAND(3u)
    s0 *= la.w * vec4(-1., -1., -0.5, -1.);
    s1.x *= -0.5 * la.w;
    float v[PX_SPLAT_G2D] = float[PX_SPLAT_G2D](s0.x, s0.y, s0.z, s0.w, s1.x, s1.y, s1.z, s1.w, s2);
    if (DET != 0u) {
      // Every slot of the pair, zeros included: the slots are the sum's terms.
      if (mine) [[unroll]] for (uint k = 0; k < PX_SPLAT_G2D; ++k) PxF32(F.g2d_isect).v[my_p * PX_SPLAT_G2D + k] = v[k];
    } else {
      [[unroll]] for (uint k = 0; k < PX_SPLAT_G2D; ++k)
        if (mine && v[k] != 0.) global_add(PxF32(F.g2d), my_g * PX_SPLAT_G2D + k, v[k]);
    }
  }
}
