// Shared by the three radix-sort passes. A workgroup is exactly one subgroup
// (the host requests full subgroups of this size), so no subgroup size is
// assumed and workgroup barriers are cheap.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require

layout(local_size_x_id = PX_SPEC_WG) in;
layout(constant_id = PX_SPEC_KEY64) const bool KEY64 = false;
layout(constant_id = PX_SPEC_VALUES) const bool VALUES = true;
layout(push_constant) uniform Push { RadixPush pc; };

uint radix_digit(PxU32 keys, uint i) {
  if (!KEY64) return (keys.v[i] >> pc.shift) & pc.digit_mask;
  uint w = pc.shift < 32 ? keys.v[2 * i] : keys.v[2 * i + 1];
  return (w >> (pc.shift & 31)) & pc.digit_mask;
}

// Rank of this lane among valid lanes with the same digit, and their count.
// Small subgroups (lavapipe: 8) compare against every lane by broadcast;
// larger ones match with 8 ballots, one per digit bit (multi-split).
void radix_rank(uint d, bool valid, out uint rank, out uint count) {
  const uint S = gl_WorkGroupSize.x;
  if (S <= 16) {
    rank = 0;
    count = 0;
    uint key = valid ? d : 0xffffffffu;
    for (uint j = 0; j < S; ++j) {
      bool same = subgroupBroadcast(key, j) == key;
      count += same ? 1u : 0u;
      rank += same && j < gl_SubgroupInvocationID ? 1u : 0u;
    }
    return;
  }
  uvec4 match = subgroupBallot(valid);
  for (uint b = 0; b < 8; ++b) {
    bool bit = ((d >> b) & 1u) != 0u;
    uvec4 bal = subgroupBallot(bit);
    match &= bit ? bal : ~bal;
  }
  rank = subgroupBallotBitCount(match & gl_SubgroupLtMask);
  count = subgroupBallotBitCount(match);
}
