#version 460
// Per-triangle bounding-box rasterizer: one invocation per triangle tests the
// raster samples of its (near-clipped) screen bounding box with an exact
// ray-triangle intersection. Pass 0: z-buffer by atomicMin on float bits.
// Pass 1: smallest triangle id among those whose z equals the z-buffer.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "scene/scene_interface.h"
#include "scene/scene_common.glsl"

layout(local_size_x = PX_SCENE_RASTER_WG) in;
layout(push_constant) uniform Push { RasterPush pc; };

void main() {
  uint tri = px_group_index() * PX_SCENE_RASTER_WG + gl_LocalInvocationID.x;
  if (tri >= pc.ntris) return;
  View vp = load_view(pc.views, pc.view);
  uvec4 t = SceneTris(pc.tris).v[tri];
  PxVec4 verts = PxVec4(pc.verts);
  vec3 v[3];
  v[0] = xf(vp.w0, vp.w1, vp.w2, verts.v[2 * t.x].xyz);
  v[1] = xf(vp.w0, vp.w1, vp.w2, verts.v[2 * t.y].xyz);
  v[2] = xf(vp.w0, vp.w1, vp.w2, verts.v[2 * t.z].xyz);
  float znear = vp.misc.y;
  // Screen bounds of the triangle clipped to z >= znear.
  vec2 lo = vec2(1e30), hi = vec2(-1e30);
  int inside = 0;
  for (int i = 0; i < 3; ++i) {
    vec3 a = v[i], b = v[(i + 1) % 3];
    if (a.z >= znear) {
      vec2 s = a.xy / a.z;
      lo = min(lo, s), hi = max(hi, s);
      ++inside;
    }
    if ((a.z >= znear) != (b.z >= znear)) {
      vec3 c = mix(a, b, (znear - a.z) / (b.z - a.z));
      vec2 s = c.xy / znear;
      lo = min(lo, s), hi = max(hi, s);
    }
  }
  if (inside == 0) return;
  uint rw = vp.size.z, rh = vp.size.w;
  vec2 plo = lo * vec2(vp.rk.x, vp.rk.y) + vec2(vp.rk.z, vp.rk.w);
  vec2 phi = hi * vec2(vp.rk.x, vp.rk.y) + vec2(vp.rk.z, vp.rk.w);
  if (phi.x < 0.0 || phi.y < 0.0 || plo.x > float(rw) || plo.y > float(rh)) return;
  int x0 = max(int(floor(plo.x - 0.5)), 0), y0 = max(int(floor(plo.y - 0.5)), 0);
  int x1 = min(int(ceil(phi.x + 0.5)), int(rw) - 1), y1 = min(int(ceil(phi.y + 0.5)), int(rh) - 1);
  PxU32 zb = PxU32(pc.zbuf);
  PxU32 ib = PxU32(pc.idbuf);
  for (int y = y0; y <= y1; ++y) {
    for (int x = x0; x <= x1; ++x) {
      vec3 d = raster_ray(vp, uint(x), uint(y));
      vec3 h = intersect(d, v[0], v[1], v[2], false);
      if (h.x < znear) continue;
      uint zbits = floatBitsToUint(h.x);
      uint idx = uint(y) * rw + uint(x);
      if (pc.pass == 0u) {
        if (zb.v[idx] > zbits) atomicMin(zb.v[idx], zbits);
      } else if (zb.v[idx] == zbits) {
        atomicMin(ib.v[idx], tri);
      }
    }
  }
}
