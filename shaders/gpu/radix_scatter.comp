#version 460
// Pass 3 of 3: stable scatter. Digit start = exclusive scan of digit totals +
// this block's column prefix. Keys are ranked within each subgroup-wide chunk
// by ballot matching on the 8 digit bits (multi-split), which keeps input
// order for equal digits, so the sort is stable.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "gpu/gpu_interface.h"
#define RADIX_B_KIN 0
#define RADIX_B_KOUT 1
#define RADIX_B_VIN 2
#define RADIX_B_VOUT 3
#define RADIX_B_HIST 4
#include "gpu/radix_common.glsl"

shared uint s_base[PX_RADIX_BINS];

void main() {
  uint block = px_group_index();
  if (block >= pc.num_blocks) return;
  uint lane = gl_LocalInvocationID.x, S = gl_WorkGroupSize.x;
  uint run = 0;
  for (uint d0 = 0; d0 < PX_RADIX_BINS; d0 += S) {
    uint d = d0 + lane;
    uint t = ld_hist(PX_RADIX_BINS * pc.num_blocks + d);
    s_base[d] = run + subgroupExclusiveAdd(t) + ld_hist(d * pc.num_blocks + block);
    run += subgroupAdd(t);
  }
  barrier();
  uint begin = block * pc.block_keys, end = min(begin + pc.block_keys, pc.n);
  for (uint i0 = begin; i0 < end; i0 += S) {
    uint i = i0 + lane;
    bool valid = i < end;
    uint d = valid ? radix_digit(i) : 0u;
    uint rank, count;
    radix_rank(d, valid, rank, count);
    uint dst = s_base[d] + rank;
    if (valid) {
      if (KEY64) {
        st_kout(2 * dst, ld_kin(2 * i));
        st_kout(2 * dst + 1, ld_kin(2 * i + 1));
      } else {
        st_kout(dst, ld_kin(i));
      }
      if (VALUES) st_vout(dst, ld_vin(i));
    }
    // The workgroup is one subgroup: a subgroup barrier orders the reads of
    // s_base above before the leaders' updates (much cheaper than barrier()
    // on lavapipe, where it is a coroutine switch).
    subgroupMemoryBarrierShared();
    subgroupBarrier();
    if (valid && rank == 0) s_base[d] += count;
    subgroupMemoryBarrierShared();
    subgroupBarrier();
  }
}
