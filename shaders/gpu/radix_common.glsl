// Shared by the three radix-sort passes. A workgroup is exactly one subgroup
// (the host requests full subgroups of this size), so no subgroup size is
// assumed and workgroup barriers are cheap.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_KHR_shader_subgroup_ballot : require

layout(local_size_x_id = PX_SPEC_WG) in;
layout(constant_id = PX_SPEC_KEY64) const bool KEY64 = false;
layout(constant_id = PX_SPEC_VALUES) const bool VALUES = true;
layout(constant_id = PX_SPEC_RADIX_BIND) const uint BIND = 0;
layout(push_constant) uniform Push { RadixPush pc; };
// BIND reaches the arrays through bindings instead of the push's addresses
// (cheaper on some lavapipe hosts); the host binds them either way. Each
// pass numbers the bindings it uses (RADIX_B_*, defined before this file).
#ifdef RADIX_B_KIN
layout(set = 0, binding = RADIX_B_KIN, std430) buffer KeysIn { uint kin_b[]; };
uint ld_kin(uint i) { return BIND != 0u ? kin_b[i] : PxU32(pc.keys_in).v[i]; }
#endif
#ifdef RADIX_B_KOUT
layout(set = 0, binding = RADIX_B_KOUT, std430) buffer KeysOut { uint kout_b[]; };
layout(set = 0, binding = RADIX_B_VIN, std430) buffer ValsIn { uint vin_b[]; };
layout(set = 0, binding = RADIX_B_VOUT, std430) buffer ValsOut { uint vout_b[]; };
uint ld_vin(uint i) { return BIND != 0u ? vin_b[i] : PxU32(pc.vals_in).v[i]; }
void st_kout(uint i, uint x) { if (BIND != 0u) kout_b[i] = x; else PxU32(pc.keys_out).v[i] = x; }
void st_vout(uint i, uint x) { if (BIND != 0u) vout_b[i] = x; else PxU32(pc.vals_out).v[i] = x; }
#endif
layout(set = 0, binding = RADIX_B_HIST, std430) buffer Hist { uint hist_b[]; };
uint ld_hist(uint i) { return BIND != 0u ? hist_b[i] : PxU32(pc.hist).v[i]; }
void st_hist(uint i, uint x) { if (BIND != 0u) hist_b[i] = x; else PxU32(pc.hist).v[i] = x; }

#ifdef RADIX_B_KIN
uint radix_digit(uint i) {
  if (!KEY64) return (ld_kin(i) >> pc.shift) & pc.digit_mask;
  uint w = pc.shift < 32 ? ld_kin(2 * i) : ld_kin(2 * i + 1);
  return (w >> (pc.shift & 31)) & pc.digit_mask;
}
#endif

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
