// Backward of rasterize_fwd, one workgroup of exactly one subgroup per tile
// (WG = subgroup size, PPT = 256 / WG pixels per lane, as the forward pass),
// walking each pixel's Gaussians back to front from its last contributor.
// Gaussian data reaches the lanes by subgroupShuffle; a Gaussian's gradient is
// summed over the tile by subgroupAdd and leaves it from lanes 0-8:
//   atomic mode        one global add per component (float atomics, or a
//                      compare-and-swap loop: rasterize_bwd_cas), lane k adding component k
//   deterministic mode a plain store into the intersection's own slot; the
//                      projection backward sums the slots in a fixed order.
// One subgroup per tile, no shared memory and no barriers: on lavapipe each
// subgroup pays the reductions and shuffles of every (Gaussian, tile) pair,
// so fewer, fuller subgroups are what makes this fast.
//   in : ranges, vals, isect_gid, proj, out_color (alpha), out_last, grad_image [P][4]
//   out: g2d [N][9] (atomic) or g2d_isect [M][9] (deterministic):
//        dL/d mean2d xy, dL/d conic a b c, dL/d opacity, dL/d rgb
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x_id = PX_SPEC_SPLAT_WG) in;
layout(constant_id = PX_SPEC_SPLAT_WG) const uint WG = 32;  // = the subgroup size
layout(constant_id = PX_SPEC_SPLAT_DET) const uint DET = 0;  // a spec constant: lavapipe would run both branches
const uint PPT = PX_SPLAT_TILE_PIXELS / WG;
layout(push_constant) uniform Push { SplatPush pc; };

void global_add(PxF32 buf, uint i, float v);

void main() {
  uint tile = px_group_index();
  if (tile >= pc.n) return;
  SplatFrame F = PxSplatFrame(pc.frame).f;
  uint lid = gl_LocalInvocationID.x;
  uint tx = tile % F.tiles_x, ty = tile / F.tiles_x;
  PxU32 ranges = PxU32(F.ranges);
  uint start = ranges.v[2 * tile], end = ranges.v[2 * tile + 1];
  PxU32 vals = PxU32(F.vals), gid = PxU32(F.isect_gid);
  PxF32 proj = PxF32(F.proj);
  vec3 bg = vec3(F.bg[0], F.bg[1], F.bg[2]);

  // Per-pixel state, PPT pixels per thread (pixel lid + k * WG of the tile,
  // as in the forward pass): a pixel outside the image has last = start.
  vec2 pf[PPT];
  uint last[PPT];
  float T[PPT], tb[PPT], last_alpha[PPT];  // tb = T_final * dot(bg, dL/dpixel)
  vec3 dpix[PPT], accum[PPT], last_color[PPT];
  uint my_max = start;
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
    my_max = max(my_max, last[k]);
  }
  uint lane = gl_SubgroupInvocationID;
  uint hi_end = subgroupMax(my_max);

  // Chunks of WG Gaussians from the back: lane l loads Gaussian hi - 1 - l.
  for (uint hi = hi_end; hi > start; hi -= min(WG, hi - start)) {
    uint cnt = min(WG, hi - start);
    vec4 la = vec4(0.), lb = vec4(0.), lc = vec4(0.);
    uint my_p = 0u, my_g = 0u;
    if (lane < cnt) {
      my_p = vals.v[hi - 1u - lane];
      my_g = gid.v[my_p];
      uint g = my_g;
      la = vec4(proj.v[12 * g], proj.v[12 * g + 1], proj.v[12 * g + 2], proj.v[12 * g + 3]);
      lb = vec4(proj.v[12 * g + 4], proj.v[12 * g + 5], proj.v[12 * g + 6], 0.);
      lc = vec4(proj.v[12 * g + 8], proj.v[12 * g + 9], proj.v[12 * g + 10], 0.);
    }
    for (uint j = 0; j < cnt; ++j) {
      vec4 A = subgroupShuffle(la, j);
      vec3 Q = subgroupShuffle(lb.xyz, j);
      vec3 c = subgroupShuffle(lc.xyz, j);
      uint i = hi - 1u - j;
      // Sums over the tile's pixels, in factored form (constants per Gaussian
      // are applied once after the reduction): g0 = sum dpw * (u, v, dx^2, dx dy),
      // g1 = (sum dpw dy^2, sum dpw, sum w dL/dr, sum w dL/dg), g2 = sum w dL/db,
      // with dpw = G dL/dalpha where alpha is not clamped.
      vec4 g0 = vec4(0.), g1 = vec4(0.);
      float g2 = 0.;
      float hx = -0.5 * Q.x, hz = -0.5 * Q.z;
      [[unroll]] for (int k = 0; k < PPT; ++k) {
        vec2 d = A.xy - pf[k];
        float power = d.x * (hx * d.x - Q.y * d.y) + hz * d.y * d.y;
        float G = exp(power);
        float raw = A.w * G;
        // A pixel the Gaussian does not reach gets alpha 0: T, w and the
        // colour fold below are then no-ops, so only dpw needs the mask.
        bool ok = i < last[k] && power <= 0. && raw >= PX_SPLAT_ALPHA_MIN;
        float alpha = ok ? min(PX_SPLAT_ALPHA_MAX, raw) : 0.;
        float ia = 1. / (1. - alpha);
        T[k] *= ia;
        float w = alpha * T[k];
        g1.zw += w * dpix[k].xy;
        g2 += w * dpix[k].z;
        accum[k] += last_alpha[k] * (last_color[k] - accum[k]);
        last_color[k] = c;
        last_alpha[k] = alpha;
        float dalpha = dot(c - accum[k], dpix[k]) * T[k] - tb[k] * ia;
        float dpw = ok && raw < PX_SPLAT_ALPHA_MAX ? G * dalpha : 0.;
        float ex = dpw * d.x, ey = dpw * d.y;
        g0 += vec4(dpw * (Q.x * d.x + Q.y * d.y), dpw * (Q.z * d.y + Q.y * d.x), ex * d.x, ex * d.y);
        g1.x += ey * d.y;
        g1.y += dpw;
      }
      // No "did any pixel hit" vote: on lavapipe the skipped code would run
      // masked anyway; zero sums add nothing below.
      g0 = subgroupAdd(g0);
      g1 = subgroupAdd(g1);
      g2 = subgroupAdd(g2);
      g0 *= A.w * vec4(-1., -1., -0.5, -1.);
      g1.x *= -0.5 * A.w;
      uint pj = subgroupShuffle(my_p, j), gj = subgroupShuffle(my_g, j);
      // Component k leaves from lane k: one vector atomic (or store) covers
      // up to a subgroup of components, where one lane writing all nine
      // would pay nine (on lavapipe each is a loop over the lanes).
      for (uint k0 = 0; k0 < PX_SPLAT_G2D; k0 += WG) {
        uint k = k0 + lane;
        float v = k == 0u ? g0.x : k == 1u ? g0.y : k == 2u ? g0.z : k == 3u ? g0.w : k == 4u ? g1.x
                : k == 5u ? g1.y : k == 6u ? g1.z : k == 7u ? g1.w : g2;
        if (k < PX_SPLAT_G2D) {
          if (DET != 0u) PxF32(F.g2d_isect).v[pj * PX_SPLAT_G2D + k] = v;
          else if (v != 0.) global_add(PxF32(F.g2d), gj * PX_SPLAT_G2D + k, v);
        }
      }
    }
  }
}
