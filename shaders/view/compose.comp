#version 460
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "view/view_interface.h"
layout(local_size_x = PX_VIEW_WG2, local_size_y = PX_VIEW_WG2) in;
layout(push_constant) uniform Push { ViewComposePush pc; };
uint pack8(vec3 c) {
  uvec3 b = uvec3(clamp(c, 0.0, 1.0) * 255.0 + 0.5);
  return pc.bgra != 0u ? (b.z | b.y << 8 | b.x << 16 | 0xff000000u) : (b.x | b.y << 8 | b.z << 16 | 0xff000000u);
}
// The layers' colour ramp (engine/view/scene.cpp ramp()): blue, green, yellow, red.
vec3 ramp(float t) {
  t = clamp(t, 0.0, 1.0);
  return vec3(clamp(2.0 * t - 0.5, 0.0, 1.0), clamp(1.5 - abs(2.0 * t - 1.0) * 1.5, 0.0, 1.0), clamp(1.0 - 2.0 * t, 0.0, 1.0));
}
void main() {
  uvec2 o = gl_GlobalInvocationID.xy;
  if (o.x >= pc.w || o.y >= pc.h) return;
  // Nearest source pixel of the render resolution.
  uint sx = min(pc.rw - 1u, o.x * pc.rw / pc.w), sy = min(pc.rh - 1u, o.y * pc.rh / pc.h);
  uint k = sy * pc.rw + sx;
  vec3 c = vec3(pc.bg[0], pc.bg[1], pc.bg[2]);
  float splat_z = 1e30;
  if (!px_is_null(pc.splat_color)) {
    vec4 s = PxVec4(pc.splat_color).v[k];
    c = s.rgb;
    // Expected depth where the splats are mostly opaque; points show in front of it.
    if (s.a > 0.5) splat_z = PxF32(pc.splat_depth).v[k] / s.a;
  }
  uint out_word = pack8(c);
  float z = splat_z;
  if (!px_is_null(pc.pt_depth)) {
    uint d = PxU32(pc.pt_depth).v[k];
    float pz = exp2(float(d) / 33554432.0 - 64.0);
    if (d != PX_VIEW_EMPTY && pz < splat_z) {
      uint p = PxU32(pc.pt_color).v[k];
      vec3 pcol = vec3(p & 255u, (p >> 8) & 255u, (p >> 16) & 255u);
      out_word = pack8(pcol / 255.0);
      z = pz;
    }
  }
  if (pc.depth_mode != 0u)
    out_word = pack8(z < 1e29 ? ramp((z - pc.near) / max(pc.far - pc.near, 1e-12)) : vec3(pc.bg[0], pc.bg[1], pc.bg[2]));
  PxU32(pc.dst).v[o.y * pc.w + o.x] = out_word;
}
