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
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_TILE_PIXELS) in;
layout(push_constant) uniform Push { SplatPush pc; };

#define B PX_SPLAT_BWD_BATCH
shared vec4 s_a[B];  // x y depth opacity
shared vec4 s_b[B];  // conic a b c, -
shared vec4 s_c[B];  // rgb, -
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
  uvec2 pix = uvec2(tx * PX_SPLAT_TILE + lid % PX_SPLAT_TILE, ty * PX_SPLAT_TILE + lid / PX_SPLAT_TILE);
  bool inside = pix.x < F.width && pix.y < F.height;
  vec2 pf = vec2(pix) + 0.5;
  PxU32 ranges = PxU32(F.ranges);
  uint start = ranges.v[2 * tile], end = ranges.v[2 * tile + 1];
  PxU32 vals = PxU32(F.vals), gid = PxU32(F.isect_gid);
  PxF32 proj = PxF32(F.proj);
  bool det_mode = (F.flags & PX_SPLAT_DETERMINISTIC) != 0u;

  uint p = inside ? pix.y * F.width + pix.x : 0u;
  uint last = inside ? PxU32(F.out_last).v[p] : start;
  float T = inside ? 1. - PxF32(F.out_color).v[4 * p + 3] : 1.;
  float T_final = T;
  vec3 dpix = vec3(0.);
  if (inside) {
    PxF32 gi = PxF32(F.grad_image);
    dpix = vec3(gi.v[4 * p], gi.v[4 * p + 1], gi.v[4 * p + 2]);
  }
  vec3 bg = vec3(F.bg[0], F.bg[1], F.bg[2]);
  float bg_dot = dot(bg, dpix);
  vec3 accum = vec3(0.);
  vec3 last_color = vec3(0.);
  float last_alpha = 0.;

  if (lid == 0u) s_maxlast = start;
  barrier();
  if (inside) atomicMax(s_maxlast, last);
  barrier();
  uint hi_end = s_maxlast;
  uint sg = gl_SubgroupID;

  // Rounds from the back: indices [lo, hi) processed in decreasing order.
  for (uint hi = hi_end; hi > start;) {
    uint lo = hi - min(B, hi - start);
    uint cnt = hi - lo;
    barrier();
    if (lid < cnt) {
      uint i = hi - 1u - lid;
      uint pi = vals.v[i];
      uint g = gid.v[pi];
      s_p[lid] = pi;
      s_g[lid] = g;
      s_a[lid] = vec4(proj.v[12 * g], proj.v[12 * g + 1], proj.v[12 * g + 2], proj.v[12 * g + 3]);
      s_b[lid] = vec4(proj.v[12 * g + 4], proj.v[12 * g + 5], proj.v[12 * g + 6], 0.);
      s_c[lid] = vec4(proj.v[12 * g + 8], proj.v[12 * g + 9], proj.v[12 * g + 10], 0.);
    }
    barrier();
    for (uint j = 0; j < cnt; ++j) {
      uint i = hi - 1u - j;
      float gr[PX_SPLAT_G2D];
      for (int k = 0; k < PX_SPLAT_G2D; ++k) gr[k] = 0.;
      if (inside && i < last) {
        vec4 A = s_a[j];
        vec3 Q = s_b[j].xyz;
        vec2 d = A.xy - pf;
        float power = -0.5 * (Q.x * d.x * d.x + Q.z * d.y * d.y) - Q.y * d.x * d.y;
        float G = exp(power);
        float raw = A.w * G;
        float alpha = min(PX_SPLAT_ALPHA_MAX, raw);
        if (power <= 0. && alpha >= PX_SPLAT_ALPHA_MIN) {
          T = T / (1. - alpha);
          vec3 c = s_c[j].xyz;
          float w = alpha * T;
          gr[6] = w * dpix.x;
          gr[7] = w * dpix.y;
          gr[8] = w * dpix.z;
          accum = last_alpha * last_color + (1. - last_alpha) * accum;
          last_color = c;
          float dalpha = dot(c - accum, dpix) * T;
          last_alpha = alpha;
          dalpha += (-T_final / (1. - alpha)) * bg_dot;
          if (raw < PX_SPLAT_ALPHA_MAX) {
            float dG = A.w * dalpha;
            float dpow = G * dG;
            gr[0] = dpow * (-Q.x * d.x - Q.y * d.y);
            gr[1] = dpow * (-Q.z * d.y - Q.y * d.x);
            gr[2] = dpow * (-0.5 * d.x * d.x);
            gr[3] = dpow * (-d.x * d.y);
            gr[4] = dpow * (-0.5 * d.y * d.y);
            gr[5] = G * dalpha;
          }
        }
      }
      for (int k = 0; k < PX_SPLAT_G2D; ++k) {
        float v = subgroupAdd(gr[k]);
        if (subgroupElect()) s_part[sg][j][k] = v;
      }
    }
    barrier();
    if (lid < cnt * PX_SPLAT_G2D) {
      uint j = lid / PX_SPLAT_G2D, k = lid % PX_SPLAT_G2D;
      float v = 0.;
      for (uint s = 0; s < gl_NumSubgroups; ++s) v += s_part[s][j][k];
      if (det_mode) PxF32(F.g2d_isect).v[s_p[j] * PX_SPLAT_G2D + k] = v;
      else if (v != 0.) global_add(PxF32(F.g2d), s_g[j] * PX_SPLAT_G2D + k, v);
    }
    hi = lo;
  }
}
