#version 460
// Ray marching with occupancy-grid skipping and sample compaction.
// pass 0: counts[r] = rays[r].y = number of samples of ray r; the host scans
//         counts in place (inclusive, gpu::Primitives::scan);
// pass 1: re-marches identically and writes samples at offsets[r], truncated
//         at cap; rays[r] = (offset, count, camera, pixel); the last ray writes total.
//   cameras [n_cameras] NerfCamera   occ_bits [cascades][res^3 / 32] uint (0 = all occupied)
//   counts [n_rays] uint (inclusive offsets after the scan)   rays [n_rays] uvec4   samples [cap] 2 x vec4   total [1] uint
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"
#include "nerf/nerf_ray.glsl"

layout(local_size_x = PX_NERF_RAY_WG) in;
layout(constant_id = PX_NERF_SPEC_PASS) const uint PASS = 0;
layout(constant_id = PX_NERF_SPEC_TRAIN) const uint TRAIN = 0;
layout(push_constant) uniform Push { MarchPush pc; };

uint mip_of(vec3 p) {
  vec3 q = abs(p - 0.5) * 2.0;
  float m = max(q.x, max(q.y, q.z));
  int e;
  frexp(m, e);  // m = f * 2^e, f in [0.5, 1)
  return uint(clamp(e, 0, int(pc.cascades) - 1));
}

bool occupied(vec3 p, uint mip, out vec3 cell_lo, out float cell) {
  float side = float(1u << mip);
  vec3 q = (p - 0.5) / side + 0.5;
  uint R = pc.occ_res;
  uvec3 c = uvec3(clamp(ivec3(floor(q * float(R))), ivec3(0), ivec3(int(R) - 1)));
  cell = side / float(R);
  cell_lo = (vec3(c) / float(R) - 0.5) * side + 0.5;
  if (px_is_null(pc.occ_bits)) return true;
  uint idx = mip * R * R * R + c.x + c.y * R + c.z * R * R;
  return (PxU32(pc.occ_bits).v[idx >> 5] & (1u << (idx & 31u))) != 0u;
}

void main() {
  uint r = px_group_index() * PX_NERF_RAY_WG + gl_LocalInvocationID.x;
  if (r >= pc.n_rays) return;
  uint rng = px_hash(pc.seed * 0x632be5abu ^ px_hash(r));
  uint cam_i, pixel;
  vec2 pix;
  NerfCamera cam;
  if (TRAIN != 0) {
    cam_i = px_hash(rng) % pc.n_cameras;
    rng = px_hash(rng ^ 0x5bd1e995u);
    cam = CamRef(pc.cameras).c[cam_i];
    pixel = rng % (cam.width * cam.height);
    pix = vec2(pixel % cam.width, pixel / cam.width) + vec2(px_u01(rng), px_u01(rng));
  } else {
    cam_i = 0;
    cam = CamRef(pc.cameras).c[0];
    pixel = pc.first_pixel + r;
    pix = vec2(pixel % cam.width, pixel / cam.width) + 0.5;
  }
  vec3 o, d;
  px_camera_ray(cam, pix, o, d);
  // AABB 0.5 +- aabb_scale/2.
  vec3 lo = vec3(0.5 - 0.5 * pc.aabb_scale), hi = vec3(0.5 + 0.5 * pc.aabb_scale);
  vec3 inv = 1.0 / mix(d, vec3(1e-9), lessThan(abs(d), vec3(1e-9)));
  vec3 t0 = (lo - o) * inv, t1 = (hi - o) * inv;
  vec3 tmn = min(t0, t1), tmx = max(t0, t1);
  float tmin = max(max(tmn.x, max(tmn.y, tmn.z)), pc.near);
  float tmax = min(tmx.x, min(tmx.y, tmx.z));
  float max_step = pc.min_step * float(1u << (pc.cascades - 1u)) * 1024.0 / float(pc.occ_res);
  uint count = 0;
  uint offset = 0, limit = 0;
  PxVec4 S = PxVec4(pc.samples);
  if (PASS == 1) {
    // counts holds the inclusive scan; pass 0 left this ray's own count in rays[r].y.
    offset = PxU32(pc.counts).v[r] - floatBitsToUint(PxVec4(pc.rays).v[r].y);
    limit = offset < pc.cap ? pc.cap - offset : 0u;
  }
  if (tmin < tmax) {
    float t = tmin + (TRAIN != 0 ? px_u01(rng) : 0.5) * pc.min_step;
    for (uint it = 0; it < 4u * pc.max_steps && count < pc.max_steps; ++it) {
      float dt = clamp(t * pc.cone_angle, pc.min_step, max_step);
      vec3 p = o + t * d;
      if (t >= tmax || any(lessThan(p, lo)) || any(greaterThan(p, hi))) break;
      uint mip = mip_of(p);
      vec3 cl;
      float cs;
      if (occupied(p, mip, cl, cs)) {
        if (PASS == 1 && count < limit) {
          S.v[2 * (offset + count)] = vec4(p, dt);
          S.v[2 * (offset + count) + 1] = vec4(d, t);
        }
        ++count;
        t += dt;
      } else {
        // Skip to where the ray leaves this cell, in whole steps.
        vec3 ex = (cl + mix(vec3(0.0), vec3(cs), greaterThan(d, vec3(0.0))) - p) * inv;
        float dist = max(min(ex.x, min(ex.y, ex.z)), 0.0);
        t += max(ceil(dist / dt), 1.0) * dt;
      }
    }
  }
  if (PASS == 0) {
    PxU32(pc.counts).v[r] = count;
    PxVec4(pc.rays).v[r] = uintBitsToFloat(uvec4(0u, count, 0u, 0u));
  } else {
    uint kept = min(count, limit);
    uvec4 info = uvec4(offset, kept, cam_i, pixel);
    PxVec4(pc.rays).v[r] = uintBitsToFloat(info);
    if (r == pc.n_rays - 1u) PxU32(pc.total).v[0] = min(offset + count, pc.cap);
  }
}
