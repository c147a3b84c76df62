#version 460
// Flying-pixel filter, one pixel per thread (see active::filter_flying_pixels):
// NaN where both neighbours along one of the 4 axes differ by more than
// max(abs_m, rel * depth). Reads `src`, writes `dst`: no pixel sees another's result.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "active/active_interface.h"

layout(local_size_x = PX_ACTIVE_WG) in;
layout(push_constant) uniform Push { TofFlyingPush pc; };
layout(binding = 0, std430) readonly buffer Src { float src[]; };
layout(binding = 1, std430) writeonly buffer Dst { float dst[]; };
layout(binding = 2, std430) buffer Count { uint removed; };

void main() {
  uint i = px_group_index() * PX_ACTIVE_WG + gl_LocalInvocationID.x;
  if (i >= pc.width * pc.out_rows) return;
  int w = int(pc.width), h = int(pc.height), x = int(i % pc.width);
  int ly = int(pc.out_first + i / pc.width), y = int(pc.y0) + ly;  // in-row, image row
  float z = src[ly * w + x];
  bool fly = false;
  if (!isnan(z) && !isinf(z)) {
    float thr = max(pc.abs_m, pc.rel * z);
    const ivec2 ax[4] = ivec2[4](ivec2(1, 0), ivec2(0, 1), ivec2(1, 1), ivec2(1, -1));
    for (int k = 0; k < 4 && !fly; ++k) {
      ivec2 p0 = ivec2(x, y) - ax[k], p1 = ivec2(x, y) + ax[k];
      if (p0.x < 0 || p1.x >= w || min(p0.y, p1.y) < 0 || max(p0.y, p1.y) >= h) continue;
      // NaN neighbours compare false and so never flag a pixel.
      int q0 = (p0.y - int(pc.y0)) * w + p0.x, q1 = (p1.y - int(pc.y0)) * w + p1.x;
      fly = abs(src[q0] - z) > thr && abs(src[q1] - z) > thr;
    }
  }
  dst[i] = fly ? uintBitsToFloat(0x7fc00000u) : z;
  if (fly) atomicAdd(removed, 1u);
}
