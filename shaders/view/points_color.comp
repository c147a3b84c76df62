#version 460
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "view/view_interface.h"
layout(local_size_x = PX_VIEW_WG) in;
layout(push_constant) uniform Push { ViewPointsPush pc; };
#include "view/points_common.glsl"
void main() {
  uint i = px_group_index() * PX_VIEW_WG + gl_LocalInvocationID.x;
  if (i >= pc.n) return;
  ivec2 p0;
  float z;
  if (!view_project(i, p0, z)) return;
  uint bits = view_depth_key(z);
  uint col = ld_rgba(i);
  for (int dy = 0; dy < int(pc.size); ++dy)
    for (int dx = 0; dx < int(pc.size); ++dx) {
      ivec2 q = p0 + ivec2(dx, dy);
      if (q.x < 0 || q.y < 0 || q.x >= int(pc.width) || q.y >= int(pc.height)) continue;
      uint k = uint(q.y) * pc.width + uint(q.x);
      if (ld_depth(k) == bits) st_color(k, col);
    }
}
