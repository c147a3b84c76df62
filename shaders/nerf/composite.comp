#version 460
// Volume rendering, per ray, front to back, stopping at transmittance < 1e-4:
//   alpha_i = 1 - exp(-sigma_i dt_i), w_i = T_i alpha_i, C = sum w_i c_i + T bg.
// TRAIN: loss against the pixel and dL/draw per sample:
//   dL/dsigma_i = dt_i <dL/dC, T_{i+1} c_i - (C - sum_{j<=i} w_j c_j)>, times sigma (d/dlog);
//   dL/dc_i = w_i dL/dC, times c(1-c) (sigmoid); samples after the stop get 0.
// Render: dst[2r] = (rgb over bg, expected depth t), dst[2r+1] = (opacity 1 - T, used as uint bits).
// COUNT (TRAIN = 2): dst[r] = samples used, from the densities alone (raw [cap] float sigma: field_fwd's
// density mode). Both run per segment of a ray with the carry (SplitPush), which flags a stopped ray.
//   rays [n_rays] uvec4 (offset, count, camera, pixel)  samples [cap] 2 x vec4
//   raw [cap] vec4   d_raw [cap] vec4   pixels [all] RGBA8   cameras via pixels' offsets
//   dst: train [n_rays] float loss, render [2 n_rays] vec4
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "nerf/nerf_interface.h"
#include "nerf/nerf_ray.glsl"

layout(local_size_x = PX_NERF_RAY_WG) in;
layout(constant_id = PX_NERF_SPEC_TRAIN) const uint TRAIN = 0;
layout(push_constant) uniform Push { CompositePush pc; };
// Training also needs the cameras (for each image's first pixel): binding 0.
layout(binding = 0, scalar) readonly buffer Cams { NerfCamera cams[]; };

void main() {
  uint r = px_group_index() * PX_NERF_RAY_WG + gl_LocalInvocationID.x;
  if (r >= pc.n_rays) return;
  uvec4 info = floatBitsToUint(PxVec4(pc.rays).v[r]);
  uint off = info.x, cnt = info.y;
  PxVec4 S = PxVec4(pc.samples), R = PxVec4(pc.raw);
  float T = 1.0;
  vec3 C = vec3(0.0);
  float depth = 0.0;
  uint used = 0, base = 0;
  if (pc.carry_in != 0) {
    vec4 k0 = PxVec4(pc.carry).v[2 * r], k1 = PxVec4(pc.carry).v[2 * r + 1];
    C = k0.rgb, depth = k0.w, T = k1.x;
    base = used = floatBitsToUint(k1.y);
  }
  for (uint i = 0; i < cnt; ++i) {
    vec4 s0 = S.v[2 * (off + i)];
    float sigma;
    vec3 c = vec3(0.0);
    if (TRAIN == 2) {
      sigma = PxF32(pc.raw).v[off + i];
    } else {
      vec4 raw = R.v[off + i];
      sigma = exp(min(raw.x, 15.0));
      c = 1.0 / (1.0 + exp(-raw.yzw));
    }
    float alpha = 1.0 - exp(-sigma * s0.w);
    float w = T * alpha;
    if (TRAIN != 2) {
      C += w * c;
      depth += w * S.v[2 * (off + i) + 1].w;
    }
    T *= 1.0 - alpha;
    used = base + i + 1;
    if (T < 1e-4) break;
  }
  if (TRAIN != 1 && !px_is_null(pc.carry)) {
    PxVec4(pc.carry).v[2 * r] = vec4(C, depth);
    PxVec4(pc.carry).v[2 * r + 1] = vec4(T, uintBitsToFloat(used), T < 1e-4 ? 1.0 : 0.0, 0.0);
  }
  if (TRAIN == 2) {
    PxU32(pc.dst).v[r] = used;
    return;
  }
  vec3 bg = vec3(pc.bg_r, pc.bg_g, pc.bg_b);
  if (TRAIN != 0 && pc.random_bg != 0) {
    uint h = px_hash(pc.seed * 0x9e3779b9u ^ px_hash(r ^ 0xabcdef01u));
    bg = vec3(px_u01(h), px_u01(h), px_u01(h));
  }
  C += T * bg;
  if (TRAIN == 0) {
    PxVec4(pc.dst).v[2 * r] = vec4(C, depth);
    PxVec4(pc.dst).v[2 * r + 1] = vec4(1.0 - T, uintBitsToFloat(used), 0.0, 0.0);
    return;
  }
  uint word = PxU32(pc.pixels).v[cams[info.z].image_offset + info.w];
  vec4 px = unpackUnorm4x8(word);
  vec3 gt = px.rgb * px.a + bg * (1.0 - px.a);
  vec3 e = C - gt;
  vec3 dC;
  float loss;
  if (pc.loss == 1) {  // Huber, delta 0.1
    vec3 ae = abs(e);
    vec3 q = mix(0.5 * e * e, 0.1 * (ae - 0.05), greaterThan(ae, vec3(0.1)));
    loss = (q.x + q.y + q.z) / 3.0;
    dC = clamp(e, -0.1, 0.1) / 3.0;
  } else {
    loss = dot(e, e) / 3.0;
    dC = 2.0 * e / 3.0;
  }
  PxF32(pc.dst).v[r] = loss;
  dC *= pc.grad_scale;
  PxVec4 G = PxVec4(pc.d_raw);
  float Ti = 1.0;
  vec3 prefix = vec3(0.0);
  for (uint i = 0; i < cnt; ++i) {
    if (i >= used) {
      G.v[off + i] = vec4(0.0);
      continue;
    }
    vec4 raw = R.v[off + i];
    float dt = S.v[2 * (off + i)].w;
    float sigma = exp(min(raw.x, 15.0));
    float alpha = 1.0 - exp(-sigma * dt);
    vec3 c = 1.0 / (1.0 + exp(-raw.yzw));
    float w = Ti * alpha;
    prefix += w * c;
    float Tn = Ti * (1.0 - alpha);
    float dsig = dt * dot(dC, Tn * c - (C - prefix));
    vec3 dc = dC * w * c * (1.0 - c);
    G.v[off + i] = vec4(raw.x < 15.0 ? dsig * sigma : 0.0, dc);
    Ti = Tn;
  }
}
