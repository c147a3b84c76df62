// Backward of rasterize_fwd, one workgroup per tile, walking each pixel's
// Gaussians back to front from its last contributor. Gradients are reduced
// over the tile before they leave it: subgroupAdd, then a fixed-order sum
// of the subgroup partials in shared memory, PX_SPLAT_BWD_BATCH Gaussians per
// round. Then, per (Gaussian, tile):
//   atomic mode        one global add per component (float atomics, or a
//                      compare-and-swap loop: rasterize_bwd_cas)
//   deterministic mode a plain store into the intersection's own slot; the
//                      projection backward sums the slots in a fixed order.
//   in : ranges, vals, isect_gid, proj, out_color (alpha), out_last, grad_image [P][4]
//   out: g2d [N][9] (atomic) or g2d_isect [M][9] (deterministic):
//        dL/d mean2d xy, dL/d conic a b c, dL/d opacity, dL/d rgb
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_shuffle : require
#extension GL_KHR_shader_subgroup_vote : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_RASTER_WG) in;
layout(push_constant) uniform Push { SplatPush pc; };

#define B PX_SPLAT_BWD_BATCH
#define PPT PX_SPLAT_PPT
shared uint s_p[B];  // pre-sort intersection index
shared uint s_g[B];  // Gaussian
shared float s_part[PX_SPLAT_MAX_SUBGROUPS][B][PX_SPLAT_G2D];
shared uint s_maxlast;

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
  bool det_mode = (F.flags & PX_SPLAT_DETERMINISTIC) != 0u;
  vec3 bg = vec3(F.bg[0], F.bg[1], F.bg[2]);

  // Per-pixel state, PPT pixels per thread (rows 16 / PPT apart); kept small
  // so it stays in registers: a pixel outside the image has last = start.
  const uint ROWS = PX_SPLAT_TILE / PPT;
  vec2 pf0 = vec2(tx * PX_SPLAT_TILE + lid % PX_SPLAT_TILE, ty * PX_SPLAT_TILE + lid / PX_SPLAT_TILE) + 0.5;
  uint last[PPT];
  float T[PPT], tb[PPT], last_alpha[PPT];  // tb = T_final * dot(bg, dL/dpixel)
  vec3 dpix[PPT], accum[PPT], last_color[PPT];
  uint my_max = start;
  [[unroll]] for (int k = 0; k < PPT; ++k) {
    uvec2 pix = uvec2(pf0 + vec2(0., float(uint(k) * ROWS)));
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
  if (lid == 0u) s_maxlast = start;
  barrier();
  atomicMax(s_maxlast, my_max);
  barrier();
  uint hi_end = s_maxlast;
  uint sg = gl_SubgroupID;
  uint SG = gl_SubgroupSize, lane = gl_SubgroupInvocationID;

  // Rounds from the back: indices [lo, hi) processed in decreasing order.
  for (uint hi = hi_end; hi > start;) {
    uint lo = hi - min(B, hi - start);
    uint cnt = hi - lo;
    barrier();
    if (lid < cnt) {
      uint pi = vals.v[hi - 1u - lid];
      s_p[lid] = pi;
      s_g[lid] = gid.v[pi];
    }
    // Gaussian data reaches the lanes by subgroupShuffle, a chunk of SG at a time.
    for (uint c0 = 0; c0 < cnt; c0 += SG) {
      vec4 la = vec4(0.), lb = vec4(0.), lc = vec4(0.);
      if (c0 + lane < cnt) {
        uint g = gid.v[vals.v[hi - 1u - c0 - lane]];
        la = vec4(proj.v[12 * g], proj.v[12 * g + 1], proj.v[12 * g + 2], proj.v[12 * g + 3]);
        lb = vec4(proj.v[12 * g + 4], proj.v[12 * g + 5], proj.v[12 * g + 6], 0.);
        lc = vec4(proj.v[12 * g + 8], proj.v[12 * g + 9], proj.v[12 * g + 10], 0.);
      }
      uint cc = min(SG, cnt - c0);
      for (uint jj = 0; jj < cc; ++jj) {
        uint j = c0 + jj;
        vec4 A = subgroupShuffle(la, jj);
        vec3 Q = subgroupShuffle(lb.xyz, jj);
        vec3 c = subgroupShuffle(lc.xyz, jj);
        uint i = hi - 1u - j;
        vec4 g0 = vec4(0.), g1 = vec4(0.);  // mean xy, conic a b | conic c, opacity, r g
        float g2 = 0.;                      // b
        bool hit = false;
        [[unroll]] for (int k = 0; k < PPT; ++k) {
          if (i >= last[k]) continue;
          vec2 d = A.xy - (pf0 + vec2(0., float(uint(k) * ROWS)));
          float power = -0.5 * (Q.x * d.x * d.x + Q.z * d.y * d.y) - Q.y * d.x * d.y;
          float G = exp(power);
          float raw = A.w * G;
          float alpha = min(PX_SPLAT_ALPHA_MAX, raw);
          if (power > 0. || alpha < PX_SPLAT_ALPHA_MIN) continue;
          hit = true;
          T[k] = T[k] / (1. - alpha);
          float w = alpha * T[k];
          g1.zw += w * dpix[k].xy;
          g2 += w * dpix[k].z;
          accum[k] = last_alpha[k] * last_color[k] + (1. - last_alpha[k]) * accum[k];
          last_color[k] = c;
          float dalpha = dot(c - accum[k], dpix[k]) * T[k];
          last_alpha[k] = alpha;
          dalpha -= tb[k] / (1. - alpha);
          if (raw < PX_SPLAT_ALPHA_MAX) {
            float dpow = G * A.w * dalpha;
            g0 += dpow * vec4(-Q.x * d.x - Q.y * d.y, -Q.z * d.y - Q.y * d.x, -0.5 * d.x * d.x, -d.x * d.y);
            g1.x += dpow * (-0.5 * d.y * d.y);
            g1.y += G * dalpha;
          }
        }
        if (subgroupAny(hit)) {
          g0 = subgroupAdd(g0);
          g1 = subgroupAdd(g1);
          g2 = subgroupAdd(g2);
        }
        if (subgroupElect()) {
          s_part[sg][j][0] = g0.x; s_part[sg][j][1] = g0.y; s_part[sg][j][2] = g0.z;
          s_part[sg][j][3] = g0.w; s_part[sg][j][4] = g1.x; s_part[sg][j][5] = g1.y;
          s_part[sg][j][6] = g1.z; s_part[sg][j][7] = g1.w; s_part[sg][j][8] = g2;
        }
      }
    }
    barrier();
    for (uint t = lid; t < cnt * PX_SPLAT_G2D; t += PX_SPLAT_RASTER_WG) {
      uint j = t / PX_SPLAT_G2D, k = t % PX_SPLAT_G2D;
      float v = 0.;
      for (uint s = 0; s < gl_NumSubgroups; ++s) v += s_part[s][j][k];
      if (det_mode) PxF32(F.g2d_isect).v[s_p[j] * PX_SPLAT_G2D + k] = v;
      else if (v != 0.) global_add(PxF32(F.g2d), s_g[j] * PX_SPLAT_G2D + k, v);
    }
    hi = lo;
  }
}
