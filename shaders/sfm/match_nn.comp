#version 460
// Brute-force matching: for every query descriptor, the largest and second
// largest dot product with the database descriptors and the index of the
// largest (the lowest index on ties), as a register-blocked GEMM. A
// workgroup is one subgroup; each lane holds PX_MATCH_QB queries unpacked
// to floats, the lanes load a slab of one database descriptor each, and the
// slab reaches every lane through subgroupShuffle, so each database word is
// loaded once per workgroup. Products of uint8 sum to at most 255^2 * 128 <
// 2^24: float sums are exact integers, the same on every device and the CPU.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common/px.glsl"
#include "sfm/sfm_interface.h"

layout(local_size_x_id = PX_SPEC_MATCH_SG) in;
layout(push_constant) uniform Push { MatchPush pc; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxUVec4 { uvec4 v[]; };

const int QB = PX_MATCH_QB;

void main() {
  uint lane = gl_SubgroupInvocationID, SG = gl_WorkGroupSize.x;
  uint q0 = px_group_index() * SG * QB + lane * QB;
  if (q0 - lane * QB >= pc.nq) return;  // the whole workgroup is past the end
  PxUVec4 Q = PxUVec4(pc.query), D = PxUVec4(pc.db);
  float q[QB][128];
  [[unroll]] for (int j = 0; j < QB; ++j) {
    uint qi = min(q0 + uint(j), pc.nq - 1u);
    [[unroll]] for (int c = 0; c < 8; ++c) {
      uvec4 wd = Q.v[qi * 8u + uint(c)];
      [[unroll]] for (int e = 0; e < 16; ++e) q[j][16 * c + e] = float((wd[e >> 2] >> (8 * (e & 3))) & 0xffu);
    }
  }
  float best[QB], second[QB];
  uint best_i[QB];
  [[unroll]] for (int j = 0; j < QB; ++j) best[j] = 0.0, second[j] = 0.0, best_i[j] = 0xffffffffu;
  for (uint base = 0u; base < pc.nd; base += SG) {
    uvec4 mine[8];
    uint di = min(base + lane, pc.nd - 1u);
    [[unroll]] for (int c = 0; c < 8; ++c) mine[c] = D.v[di * 8u + uint(c)];
    uint count = min(SG, pc.nd - base);
    for (uint k = 0u; k < count; ++k) {
      float dot[QB];
      [[unroll]] for (int j = 0; j < QB; ++j) dot[j] = 0.0;
      [[unroll]] for (int c = 0; c < 8; ++c) {
        uvec4 wd = subgroupShuffle(mine[c], k);
        [[unroll]] for (int e = 0; e < 16; ++e) {
          float b = float((wd[e >> 2] >> (8 * (e & 3))) & 0xffu);
          [[unroll]] for (int j = 0; j < QB; ++j) dot[j] += q[j][16 * c + e] * b;
        }
      }
      [[unroll]] for (int j = 0; j < QB; ++j) {
        if (dot[j] > best[j]) second[j] = best[j], best[j] = dot[j], best_i[j] = base + k;
        else if (dot[j] > second[j]) second[j] = dot[j];
      }
    }
  }
  PxUVec4 out_nn = PxUVec4(pc.result);
  [[unroll]] for (int j = 0; j < QB; ++j)
    if (q0 + uint(j) < pc.nq) out_nn.v[q0 + uint(j)] = uvec4(uint(best[j]), uint(second[j]), best_i[j], 0u);
}
