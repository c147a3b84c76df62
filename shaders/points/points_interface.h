// Push constants shared by engine/points/voxel_gpu.cpp and shaders/points/*.comp.
#ifndef PX_POINTS_INTERFACE_H
#define PX_POINTS_INTERFACE_H
#include "common/interface.h"

#define PX_VOXEL_WG 256

// voxel_keys: key[i] = x + nx * (y + ny * z) of point i, val[i] = i.
struct VoxelKeyPush {
  PX_ADDR pos;   // [n] vec3 (scalar layout), positions relative to the grid origin
  PX_ADDR keys;  // [n] uint
  PX_ADDR vals;  // [n] uint
  PX_FLOAT inv_voxel;
  PX_UINT nx;
  PX_UINT ny;
  PX_UINT n;
};

// voxel_flags: flag[i] = 1 where sorted key i starts a run.
struct VoxelFlagPush {
  PX_ADDR keys;   // [n] uint, sorted
  PX_ADDR flags;  // [n] uint
  PX_UINT n;
  PX_UINT pad;
};

// voxel_centroid: the head of each run averages its run in sorted order
// (fixed order: bit-identical reruns) into out[seg[i]].
struct VoxelCentroidPush {
  PX_ADDR pos;    // [n] vec3
  PX_ADDR vals;   // [n] uint, point index per sorted slot
  PX_ADDR flags;  // [n] uint
  PX_ADDR seg;    // [n] uint, exclusive scan of flags
  PX_ADDR dst;    // [voxels] vec3, relative to the origin
  PX_UINT n;
  PX_UINT pad;
};

#ifdef __cplusplus
static_assert(sizeof(VoxelKeyPush) == 40);
static_assert(sizeof(VoxelFlagPush) == 24);
static_assert(sizeof(VoxelCentroidPush) == 48);
#endif
#endif
