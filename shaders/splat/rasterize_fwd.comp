#version 460
// Front-to-back blending, one workgroup of exactly one subgroup per 16x16
// tile, PPT = 256 / WG pixels per lane (pixel lid + k * WG). Alpha is clamped to 0.99, alphas below 1/255 are
// skipped and a pixel stops once its transmittance would drop below 1e-4
// (the reference's rules).
// No shared memory and no barriers: the subgroup walks the tile's list, lane l
// loading Gaussian base + l and subgroupShuffle handing it to the other lanes.
// The tile is cut into BANDS bands of rows; a Gaussian is handed to a band
// only if its alpha >= 1/255 ellipse reaches the band (rect_hits, the
// binning test) and the band still has a live pixel. lavapipe runs both sides
// of a branch, so the skip is a loop over the ballot of the lanes that hit:
// only a loop's exit saves work there. Skipped pairs would have blended
// nothing, so the image is the same.
//   in : ranges [T][2], vals [M], isect_gid [M], proj [N][12]
//   out: out_color [P][4] (rgb + T_final * bg, alpha = 1 - T_final),
//        out_depth [P] (sum of w z), out_last [P] (sorted index past the last contributor)
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_shuffle : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_KHR_shader_subgroup_ballot : require

layout(local_size_x_id = PX_SPEC_SPLAT_WG) in;
layout(constant_id = PX_SPEC_SPLAT_WG) const uint WG = 32;  // = the subgroup size
const uint PPT = PX_SPLAT_TILE_PIXELS / WG;
#include "splat/splat_band.glsl"
layout(push_constant) uniform Push { SplatPush pc; };

// One band: the ballot of lanes whose Gaussian reaches it, then each of those
// Gaussians in list order over the band's pixels. Branch-free body: a pixel
// that is done, or that the Gaussian misses, takes w = 0 and keeps its state.
// (A macro, not a function: the state arrays are spec-constant sized.)
#define PX_BLEND_BAND(bd)                                                                                \
  if (bd < BANDS) {                                                                                      \
    bool band_done = true;                                                                               \
    [[unroll]] for (uint kk = 0; kk < PPB; ++kk) band_done = band_done && done[bd * PPB + kk];          \
    band_done = subgroupAll(band_done); /* in uniform control flow, not behind && */                     \
    bool hit = live && !band_done && band_hits(a.xy, b.xyz, tau, tx, ty, bd);                            \
    uvec4 bits = subgroupBallot(hit);                                                                    \
    [[unroll]] for (uint w = 0; w < WORDS; ++w) {                                                        \
      uint mask = bits[w];                                                                               \
      while (mask != 0u) {                                                                               \
        uint j = 32u * w + uint(findLSB(mask));                                                          \
        mask &= mask - 1u;                                                                               \
        vec4 A = subgroupShuffle(a, j);                                                                  \
        vec3 Q = subgroupShuffle(b.xyz, j);                                                              \
        vec3 col = subgroupShuffle(c.xyz, j);                                                            \
        float hx = -0.5 * Q.x, hz = -0.5 * Q.z;                                                          \
        [[unroll]] for (uint kk = 0; kk < PPB; ++kk) {                                                   \
          uint k = bd * PPB + kk;                                                                        \
          vec2 d = A.xy - pf[k];                                                                         \
          float power = d.x * (hx * d.x - Q.y * d.y) + hz * d.y * d.y;                                   \
          float alpha = min(PX_SPLAT_ALPHA_MAX, A.w * exp(power));                                       \
          bool ok = !done[k] && power <= 0. && alpha >= PX_SPLAT_ALPHA_MIN;                              \
          float nT = T[k] * (1. - alpha);                                                                \
          bool stop = ok && nT < PX_SPLAT_T_MIN;                                                         \
          bool take = ok && !stop;                                                                       \
          float wt = take ? alpha * T[k] : 0.;                                                           \
          C[k] += wt * col;                                                                              \
          D[k] += wt * A.z;                                                                              \
          T[k] = take ? nT : T[k];                                                                       \
          last[k] = take ? base + j + 1u : last[k];                                                      \
          done[k] = done[k] || stop;                                                                     \
        }                                                                                                \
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
  uint SG = gl_SubgroupSize, lane = gl_SubgroupInvocationID;

  vec2 pf[PPT];
  bool inside[PPT], done[PPT];
  float T[PPT], D[PPT];
  vec3 C[PPT];
  uint last[PPT];
  bool all_done = true;
  [[unroll]] for (int k = 0; k < PPT; ++k) {
    uint q = lid + uint(k) * WG;
    uvec2 pix = uvec2(tx * PX_SPLAT_TILE + q % PX_SPLAT_TILE, ty * PX_SPLAT_TILE + q / PX_SPLAT_TILE);
    inside[k] = pix.x < F.width && pix.y < F.height;
    pf[k] = vec2(pix) + 0.5;
    done[k] = !inside[k];
    all_done = all_done && done[k];
    T[k] = 1.;
    D[k] = 0.;
    C[k] = vec3(0.);
    last[k] = start;
  }
  for (uint base = start; base < end; base += SG) {
    if (subgroupAll(all_done)) break;
    uint i = base + lane;
    bool live = i < end;
    vec4 a = vec4(0.), b = vec4(1., 0., 1., 0.), c = vec4(0.);
    if (live) {
      uint g = gid.v[vals.v[i]];
      splat_load_blend(F.proj, g, a, b, c);
    }
    float tau = splat_tau(a.w);
    PX_BLEND_BAND(0u)
    PX_BLEND_BAND(1u)
    PX_BLEND_BAND(2u)
    PX_BLEND_BAND(3u)
    all_done = true;
    [[unroll]] for (int k = 0; k < PPT; ++k) all_done = all_done && done[k];
  }
  vec3 bg = vec3(F.bg[0], F.bg[1], F.bg[2]);
  PxF32 oc = PxF32(F.out_color);
  [[unroll]] for (int k = 0; k < PPT; ++k) {
    if (!inside[k]) continue;
    uint q = lid + uint(k) * WG;
    uint p = (ty * PX_SPLAT_TILE + q / PX_SPLAT_TILE) * F.width + tx * PX_SPLAT_TILE + q % PX_SPLAT_TILE;
    vec3 o = C[k] + T[k] * bg;
    oc.v[4 * p] = o.x;
    oc.v[4 * p + 1] = o.y;
    oc.v[4 * p + 2] = o.z;
    oc.v[4 * p + 3] = 1. - T[k];
    PxF32(F.out_depth).v[p] = D[k];
    PxU32(F.out_last).v[p] = last[k];
  }
}
