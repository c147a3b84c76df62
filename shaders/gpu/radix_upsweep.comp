#version 460
// Pass 1 of 3: per-block digit histogram, stored column-major (digit-major) so
// radix_scan reads each digit's column contiguously.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "gpu/gpu_interface.h"
#define RADIX_B_KIN 0
#define RADIX_B_HIST 1
#include "gpu/radix_common.glsl"

shared uint s_hist[PX_RADIX_BINS];

void main() {
  uint block = px_group_index();
  if (block >= pc.num_blocks) return;
  uint lane = gl_LocalInvocationID.x, S = gl_WorkGroupSize.x;
  for (uint d = lane; d < PX_RADIX_BINS; d += S) s_hist[d] = 0;
  barrier();
  uint begin = block * pc.block_keys, end = min(begin + pc.block_keys, pc.n);
  // Ranked counting: one leader per distinct digit adds its count, so no
  // shared atomics (scalarised on lavapipe).
  for (uint i0 = begin; i0 < end; i0 += S) {
    uint i = i0 + lane;
    bool valid = i < end;
    uint d = valid ? radix_digit(i) : 0u;
    uint rank, count;
    radix_rank(d, valid, rank, count);
    if (valid && rank == 0) s_hist[d] += count;
    subgroupMemoryBarrierShared();
    subgroupBarrier();
  }
  barrier();
  for (uint d = lane; d < PX_RADIX_BINS; d += S) st_hist(d * pc.num_blocks + block, s_hist[d]);
}
