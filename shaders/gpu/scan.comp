#version 460
// Block scan (reduce-then-scan, no decoupled look-back: Vulkan gives no
// forward-progress guarantee). Each thread scans ITEMS contiguous elements,
// then thread totals are scanned across subgroups of any size; block offsets
// from the level above are added when given.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "common/px.glsl"
#include "gpu/gpu_interface.h"

layout(local_size_x = PX_SCAN_WG) in;
layout(constant_id = PX_SPEC_SCALAR) const uint SCALAR = 0;  // 0 uint, 2 float
layout(constant_id = PX_SPEC_INCLUSIVE) const uint INCLUSIVE = 0;
layout(push_constant) uniform Push { ScanPush pc; };

shared uint s_sg[PX_SCAN_WG];  // per-subgroup totals (>= 1 lane per subgroup)

uint add(uint a, uint b) { return SCALAR == 2 ? floatBitsToUint(uintBitsToFloat(a) + uintBitsToFloat(b)) : a + b; }

void main() {
  uint g = px_group_index();
  uint base = g * PX_SCAN_BLOCK;
  if (base >= pc.n) return;
  uint lid = gl_LocalInvocationID.x;
  uint start = base + lid * PX_SCAN_ITEMS;
  PxU32 src = PxU32(pc.src);
  uint v[PX_SCAN_ITEMS];
  uint total = add(0u, 0u);
  for (uint k = 0; k < PX_SCAN_ITEMS; ++k) {
    uint i = start + k;
    v[k] = i < pc.n ? src.v[i] : add(0u, 0u);
    total = add(total, v[k]);
  }
  uint excl;
  if (SCALAR == 2) excl = floatBitsToUint(subgroupExclusiveAdd(uintBitsToFloat(total)));
  else excl = subgroupExclusiveAdd(total);
  if (gl_SubgroupInvocationID == subgroupMax(gl_SubgroupInvocationID)) s_sg[gl_SubgroupID] = add(excl, total);
  barrier();
  if (lid == 0) {
    uint run = px_is_null(pc.offsets) ? add(0u, 0u) : PxU32(pc.offsets).v[g];
    for (uint s = 0; s < gl_NumSubgroups; ++s) {
      uint t = s_sg[s];
      s_sg[s] = run;
      run = add(run, t);
    }
  }
  barrier();
  uint run = add(s_sg[gl_SubgroupID], excl);
  PxU32 dst = PxU32(pc.dst);
  for (uint k = 0; k < PX_SCAN_ITEMS; ++k) {
    uint i = start + k;
    uint next = add(run, v[k]);
    if (i < pc.n) dst.v[i] = INCLUSIVE != 0 ? next : run;
    run = next;
  }
}
