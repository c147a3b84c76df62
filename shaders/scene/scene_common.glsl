// Shared by raster.comp and resolve.comp: buffers, camera rays, triangles.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer SceneTris { uvec4 v[]; };

// ViewParams loaded as vec4s (no arrays in registers: LLVM keeps struct
// arrays in memory, which made the resolve 3x slower on lavapipe).
struct View {
  vec4 w0, w1, w2;  // world -> camera rows
  vec4 c0, c1, c2;  // camera -> world rows
  vec4 k, dist, rk, misc;
  uvec4 size, opts;
};
View load_view(uvec2 addr, uint i) {
  PxVec4 b = PxVec4(addr);
  uint o = 12u * i;
  View v;
  v.w0 = b.v[o], v.w1 = b.v[o + 1u], v.w2 = b.v[o + 2u];
  v.c0 = b.v[o + 3u], v.c1 = b.v[o + 4u], v.c2 = b.v[o + 5u];
  v.k = b.v[o + 6u], v.dist = b.v[o + 7u], v.rk = b.v[o + 8u], v.misc = b.v[o + 9u];
  v.size = floatBitsToUint(b.v[o + 10u]), v.opts = floatBitsToUint(b.v[o + 11u]);
  return v;
}
vec3 xf(vec4 r0, vec4 r1, vec4 r2, vec3 p) {
  return vec3(dot(r0.xyz, p) + r0.w, dot(r1.xyz, p) + r1.w, dot(r2.xyz, p) + r2.w);
}

// Camera-space ray direction (x, y, 1) through the centre of raster sample (rx, ry).
vec3 raster_ray(View vp, uint rx, uint ry) {
  return vec3((float(rx) + 0.5 - vp.rk.z) / vp.rk.x, (float(ry) + 0.5 - vp.rk.w) / vp.rk.y, 1.0);
}

// Ray from the camera centre along d (d.z = 1) against a camera-space
// triangle: returns (t = z, b1, b2) or t < 0 on a miss. The small tolerance
// closes cracks along shared edges (both sides may then report a hit).
vec3 intersect(vec3 d, vec3 v0, vec3 v1, vec3 v2, bool clamp_miss) {
  vec3 e1 = v1 - v0, e2 = v2 - v0;
  vec3 p = cross(d, e2);
  float det = dot(e1, p);
  if (abs(det) < 1e-20) return vec3(-1.0, 0.0, 0.0);
  float inv = 1.0 / det;
  vec3 s = -v0;
  float u = dot(s, p) * inv;
  vec3 q = cross(s, e1);
  float v = dot(d, q) * inv;
  float t = dot(e2, q) * inv;
  const float eps = 1e-5;
  if (!clamp_miss && (u < -eps || v < -eps || u + v > 1.0 + eps)) return vec3(-1.0, 0.0, 0.0);
  return vec3(t, u, v);
}

// OpenCV distortion helpers. TODO(dedupe): engine/geometry (branch calib)
// owns the C++ model; this mirrors scene/distortion.h.
vec2 distort(vec2 x, vec4 d, float k3) {
  float r2 = dot(x, x);
  float radial = 1.0 + r2 * (d.x + r2 * (d.y + r2 * k3));
  float xy = x.x * x.y;
  return vec2(x.x * radial + 2.0 * d.z * xy + d.w * (r2 + 2.0 * x.x * x.x),
              x.y * radial + d.z * (r2 + 2.0 * x.y * x.y) + 2.0 * d.w * xy);
}
// Inverse of distort by fixed-point iteration (as OpenCV's undistortPoints).
vec2 undistort(vec2 xd, vec4 d, float k3) {
  vec2 x = xd;
  for (int i = 0; i < 20; ++i) {
    float r2 = dot(x, x);
    float radial = 1.0 + r2 * (d.x + r2 * (d.y + r2 * k3));
    float xy = x.x * x.y;
    vec2 tang = vec2(2.0 * d.z * xy + d.w * (r2 + 2.0 * x.x * x.x), d.z * (r2 + 2.0 * x.y * x.y) + 2.0 * d.w * xy);
    x = (xd - tang) / radial;
  }
  return x;
}
