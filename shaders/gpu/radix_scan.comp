#version 460
// Pass 2 of 3: one workgroup per digit scans that digit's column over blocks
// (exclusive, in place) and writes the digit's total after the histogram.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "gpu/gpu_interface.h"
#define RADIX_B_HIST 0
#include "gpu/radix_common.glsl"

void main() {
  uint d = gl_WorkGroupID.x;
  uint lane = gl_LocalInvocationID.x, S = gl_WorkGroupSize.x;
  uint col = d * pc.num_blocks, run = 0;
  for (uint b0 = 0; b0 < pc.num_blocks; b0 += S) {
    uint b = b0 + lane;
    uint v = b < pc.num_blocks ? ld_hist(col + b) : 0u;
    uint e = subgroupExclusiveAdd(v);
    if (b < pc.num_blocks) st_hist(col + b, run + e);
    run += subgroupAdd(v);
  }
  if (lane == 0) st_hist(PX_RADIX_BINS * pc.num_blocks + d, run);
}
