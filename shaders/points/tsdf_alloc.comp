#version 460
// Block allocation for one depth map: see TsdfAllocPush in points_interface.h.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_vote : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require
#include "common/px.glsl"
#include "points/points_interface.h"
layout(local_size_x = PX_TSDF_WG) in;
layout(push_constant) uniform Push { TsdfAllocPush pc; };
layout(binding = 0) readonly buffer Depth { float depth[]; };
layout(binding = 1) buffer Keys { uint keys[]; };
layout(binding = 2) buffer SlotBlock { uint slot_block[]; };
layout(binding = 3) buffer Stamp { uint stamp[]; };
layout(binding = 4) buffer List { uint list[]; };
layout(binding = 5) buffer Counters { uint counters[]; };
layout(binding = 6) buffer BlockKey { uint block_key[]; };

uint hash_key(uint h) {
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  h *= 0x846ca68bu;
  return h ^ (h >> 16);
}

// Plain loads before atomics: after the first frames most blocks exist and
// are already stamped, and a load is far cheaper than an atomic. A stale
// load only sends the thread on to the atomic, so the result is the same.
void insert(uint key) {
  uint s = hash_key(key) & pc.cap_mask;
  // The host keeps the load under 1/2, so probes are short; a full table
  // (impossible under that load) counts the block as out of range.
  for (uint probe = 0u; probe <= pc.cap_mask; ++probe, s = (s + 1u) & pc.cap_mask) {
    uint cur = keys[s];
    if (cur == PX_TSDF_EMPTY) {
      cur = atomicCompSwap(keys[s], PX_TSDF_EMPTY, key);
      if (cur == PX_TSDF_EMPTY) {
        uint b = atomicAdd(counters[PX_TSDF_COUNT_BLOCKS], 1u);
        slot_block[s] = b;
        if (b < pc.max_blocks) block_key[b] = key;
        cur = key;
      }
    }
    if (cur == key) {
      if (stamp[s] != pc.frame && atomicExchange(stamp[s], pc.frame) != pc.frame) list[atomicAdd(counters[PX_TSDF_COUNT_LIST], 1u)] = s;
      return;
    }
  }
  atomicAdd(counters[PX_TSDF_COUNT_RANGE], 1u);
}

uint key_of(ivec3 c) {
  ivec3 b = c + ivec3(PX_TSDF_BIAS_XY, PX_TSDF_BIAS_XY, PX_TSDF_BIAS_Z);
  if (any(lessThan(b, ivec3(0))) || b.x > 2046 || b.y > 2046 || b.z > 1022) return PX_TSDF_EMPTY;
  return uint(b.x) | (uint(b.y) << 11) | (uint(b.z) << 22);
}

void insert_block(ivec3 c) {
  uint key = key_of(c);
  if (key == PX_TSDF_EMPTY) atomicAdd(counters[PX_TSDF_COUNT_RANGE], 1u);
  else insert(key);
}

void main() {
  uint i = px_group_index() * PX_TSDF_WG + gl_LocalInvocationID.x;
  if (i >= pc.width * pc.height) return;
  float d = depth[i];
  if (!(d > 0.0) || d > pc.max_depth) return;
  float u = float(i % pc.width), v = float(i / pc.width);
  vec3 q = vec3((u - pc.cx) * d / pc.fx, (v - pc.cy) * d / pc.fy, d);
  vec3 p = vec3(dot(vec3(pc.r[0], pc.r[1], pc.r[2]), q) + pc.r[3], dot(vec3(pc.r[4], pc.r[5], pc.r[6]), q) + pc.r[7],
                dot(vec3(pc.r[8], pc.r[9], pc.r[10]), q) + pc.r[11]);
  ivec3 lo = ivec3(floor((p - pc.trunc) / pc.block_size)), hi = ivec3(floor((p + pc.trunc) / pc.block_size));
  // Neighbouring pixels (one subgroup) touch nearly the same blocks: the
  // lanes walk the union of their boxes together and each block some lane
  // needs is inserted once, by one lane, rather than once per pixel (global
  // atomics and lane-by-lane divergent loops are the cost on lavapipe).
  // The inserted set is the same as per pixel.
  ivec3 ulo = subgroupMin(lo), un = subgroupMax(hi) - ulo + 1;
  if (all(lessThanEqual(un, ivec3(PX_TSDF_UNION))) && un.x * un.y * un.z <= PX_TSDF_UNION * PX_TSDF_UNION) {
    uint rank = subgroupBallotExclusiveBitCount(subgroupBallot(true)), count = subgroupBallotBitCount(subgroupBallot(true));
    uint nu = uint(un.x * un.y * un.z);
    uvec2 need = uvec2(0u);  // bit k: some lane's box holds union block k
    for (uint k = 0u; k < nu; ++k) {
      ivec3 c = ulo + ivec3(k % uint(un.x), (k / uint(un.x)) % uint(un.y), k / uint(un.x * un.y));
      if (subgroupAny(all(greaterThanEqual(c, lo)) && all(lessThanEqual(c, hi)))) need[k / 32u] |= 1u << (k % 32u);
    }
    // Then the lanes insert side by side, lane r taking blocks r, r + count, ...
    for (uint k = rank; k < nu; k += count)
      if ((need[k / 32u] & (1u << (k % 32u))) != 0u) insert_block(ulo + ivec3(k % uint(un.x), (k / uint(un.x)) % uint(un.y), k / uint(un.x * un.y)));
    return;
  }
  // A depth edge inside the subgroup: each pixel its own box.
  for (int z = lo.z; z <= hi.z; ++z)
    for (int y = lo.y; y <= hi.y; ++y)
      for (int x = lo.x; x <= hi.x; ++x) insert_block(ivec3(x, y, z));
}
