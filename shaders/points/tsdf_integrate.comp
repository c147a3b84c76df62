#version 460
// Voxel update of the blocks a depth map touched: see TsdfIntegratePush in
// points_interface.h. Each voxel is owned by one thread: no atomics, so
// reruns are bit-identical.
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "points/points_interface.h"
layout(local_size_x = PX_TSDF_WG) in;
layout(push_constant) uniform Push { TsdfIntegratePush pc; };
layout(binding = 0) readonly buffer SlotBlock { uint slot_block[]; };
layout(binding = 1) readonly buffer List { uint list[]; };
layout(binding = 2) readonly buffer BlockKey { uint block_key[]; };
layout(binding = 3) readonly buffer Depth { float depth[]; };
layout(binding = 4, scalar) readonly buffer Color { vec3 color[]; };
layout(binding = 5) buffer Tsdf { float tsdf[]; };
layout(binding = 6) buffer Weight { float weight[]; };
layout(binding = 7) buffer Red { float red[]; };
layout(binding = 8) buffer Green { float green[]; };
layout(binding = 9) buffer Blue { float blue[]; };

// Branch-free after the block lookup: on lavapipe, loads under divergent
// control flow run lane by lane, so every lane loads (a clamped pixel) and
// stores (its old value when the voxel is not updated).
void main() {
  uint g = px_group_index() * PX_TSDF_WG + gl_LocalInvocationID.x;
  uint e = g / 512u, i = g % 512u;
  if (e >= pc.n_list) return;
  uint b = slot_block[list[e]], key = block_key[b];
  ivec3 k = ivec3(key & 2047u, (key >> 11) & 2047u, key >> 22) - ivec3(PX_TSDF_BIAS_XY, PX_TSDF_BIAS_XY, PX_TSDF_BIAS_Z);
  vec3 pw = (vec3(k * PX_TSDF_BLOCK + ivec3(i % 8u, (i / 8u) % 8u, i / 64u)) + 0.5) * pc.voxel;
  vec3 q = vec3(dot(vec3(pc.r[0], pc.r[1], pc.r[2]), pw) + pc.r[3], dot(vec3(pc.r[4], pc.r[5], pc.r[6]), pw) + pc.r[7],
                dot(vec3(pc.r[8], pc.r[9], pc.r[10]), pw) + pc.r[11]);
  float uf = pc.fx * q.x / q.z + pc.cx, vf = pc.fy * q.y / q.z + pc.cy;
  // Nearest pixel, halves rounded up, as the CPU volume.
  float ur = floor(uf + 0.5), vr = floor(vf + 0.5);
  bool ok = q.z > 0.0 && uf > -0.5 && vf > -0.5 && ur < float(pc.width) && vr < float(pc.height);
  uint p = ok ? uint(vr) * pc.width + uint(ur) : 0u;
  float d = depth[p], sdf = d - q.z;
  ok = ok && d > 0.0 && d <= pc.max_depth && sdf >= -pc.trunc;
  uint j = b * 512u + i;
  float w = weight[j], t = tsdf[j], w1 = w + 1.0;
  tsdf[j] = ok ? (t * w + min(1.0, sdf / pc.trunc)) / w1 : t;
  if (pc.colored != 0u) {
    vec3 c = color[p], rgb = vec3(red[j], green[j], blue[j]);
    rgb = ok ? (rgb * w + c) / w1 : rgb;
    red[j] = rgb.x, green[j] = rgb.y, blue[j] = rgb.z;
  }
  weight[j] = ok ? w1 : w;
}
