#version 460
// Binning, one thread per Gaussian: one key per tile touched (the tiles of
// its rectangle that tile_hits, as project_fwd counted them), written at the
// Gaussian's slot range from the scan of counts.
//   in : proj [N][12], counts [N], offsets [N] inclusive scan
//   out: keys [M] tile << key_depth_bits | depth key, vals [M] = pre-sort
//        index, isect_gid [M]
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatPush pc; };

void main() {
  uint g = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  if (g >= pc.n) return;
  SplatFrame F = PxSplatFrame(pc.frame).f;
  uint cnt = PxU32(F.counts).v[g];
  if (cnt == 0u) return;
  uint o = PxU32(F.offsets).v[g] - cnt;
  ProjectedSplat ps = splat_load_projected(F.proj, g);
  vec2 m = vec2(ps.x, ps.y);
  uint depth = splat_depth_key(ps.depth, F.key_depth_bits);
  ivec2 lo, hi;
  tile_rect(F, m, vec2(ps.rx, ps.ry), lo, hi);
  bool exact = uint((hi.x - lo.x) * (hi.y - lo.y)) <= PX_SPLAT_EXACT_TILES;  // as project_fwd counted
  vec3 Q = vec3(ps.conic_a, ps.conic_b, ps.conic_c);
  float tau = splat_tau(ps.opacity);
  PxU32 keys = PxU32(F.keys), vals = PxU32(F.vals), gid = PxU32(F.isect_gid);
  for (int y = lo.y; y < hi.y; ++y)
    for (int x = lo.x; x < hi.x; ++x) {
      if (exact && !tile_hits(m, Q, tau, ivec2(x, y))) continue;
      if (o >= F.n_isect) return;  // never with a correct count; guards memory
      keys.v[o] = ((uint(y) * F.tiles_x + uint(x)) << F.key_depth_bits) | depth;
      vals.v[o] = o;
      gid.v[o] = g;
      ++o;
    }
}
