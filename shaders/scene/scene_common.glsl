// Shared by raster.comp and resolve.comp: buffers, camera rays, triangles.
layout(buffer_reference, std430, buffer_reference_align = 4) buffer SceneViews { ViewParams v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer SceneTris { uvec4 v[]; };

vec3 xform(const float m[12], vec3 p) {
  return vec3(m[0] * p.x + m[1] * p.y + m[2] * p.z + m[3], m[4] * p.x + m[5] * p.y + m[6] * p.z + m[7],
              m[8] * p.x + m[9] * p.y + m[10] * p.z + m[11]);
}
vec3 rotate3(const float m[12], vec3 d) {
  return vec3(m[0] * d.x + m[1] * d.y + m[2] * d.z, m[4] * d.x + m[5] * d.y + m[6] * d.z,
              m[8] * d.x + m[9] * d.y + m[10] * d.z);
}

// Camera-space ray direction (x, y, 1) through the centre of raster sample (rx, ry).
vec3 raster_ray(ViewParams vp, uint rx, uint ry) {
  return vec3((float(rx) + 0.5 - vp.rk[2]) / vp.rk[0], (float(ry) + 0.5 - vp.rk[3]) / vp.rk[1], 1.0);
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
