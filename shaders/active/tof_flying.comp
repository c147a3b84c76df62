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
  if (i >= pc.width * pc.height) return;
  int w = int(pc.width), h = int(pc.height), x = int(i % pc.width), y = int(i / pc.width);
  float z = src[i];
  bool fly = false;
  if (!isnan(z) && !isinf(z)) {
    float thr = max(pc.abs_m, pc.rel * z);
    const ivec2 ax[4] = ivec2[4](ivec2(1, 0), ivec2(0, 1), ivec2(1, 1), ivec2(1, -1));
    for (int k = 0; k < 4 && !fly; ++k) {
      ivec2 p0 = ivec2(x, y) - ax[k], p1 = ivec2(x, y) + ax[k];
      if (p0.x < 0 || p1.x >= w || min(p0.y, p1.y) < 0 || max(p0.y, p1.y) >= h) continue;
      // NaN neighbours compare false and so never flag a pixel.
      fly = abs(src[p0.y * w + p0.x] - z) > thr && abs(src[p1.y * w + p1.x] - z) > thr;
    }
  }
  dst[i] = fly ? uintBitsToFloat(0x7fc00000u) : z;
  if (fly) atomicAdd(removed, 1u);
}
