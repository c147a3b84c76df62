// Push constants and bindings shared by engine/points/{voxel_gpu,tsdf_gpu}.cpp and shaders/points/*.comp.
#ifndef PX_POINTS_INTERFACE_H
#define PX_POINTS_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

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
  PX_UINT pad PX_ZERO;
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
  PX_UINT pad PX_ZERO;
};


// TSDF on the GPU (engine/points/tsdf_gpu.cpp): a hash of 8^3 voxel blocks,
// open addressing with linear probing over PX_TSDF_EMPTY-initialised keys.
// A key packs the block coordinate relative to the volume's origin block,
// biased: x | y << 11 | z << 22 (x, y in [0, 2046], z in [0, 1022]), so the
// all-ones word never occurs as a key.
#define PX_TSDF_WG 64
#define PX_TSDF_UNION 8  // tsdf_alloc: a subgroup shares out a union box of up to 8 blocks a side, 64 in all
#define PX_TSDF_BLOCK 8
#define PX_TSDF_EMPTY 0xffffffffu
#define PX_TSDF_BIAS_XY 1023
#define PX_TSDF_BIAS_Z 511
// counters[]: allocated blocks, blocks touched this frame, blocks out of key range.
#define PX_TSDF_COUNT_BLOCKS 0
#define PX_TSDF_COUNT_LIST 1
#define PX_TSDF_COUNT_RANGE 2

// tsdf_alloc, one thread per depth pixel: every block within trunc of the
// pixel's point (the axis-aligned box, as the CPU volume) is inserted (once
// per subgroup, walking the union of its lanes' boxes); the inserting thread
// gives the block the next storage index; a block's first
// touch in this frame (stamp[slot] != frame) appends its slot to list[].
// bindings: 0 depth [h*w] float, 1 keys [cap] uint, 2 slot_block [cap] uint,
// 3 stamp [cap] uint, 4 list [cap] uint, 5 counters [4] uint,
// 6 block_key [max_blocks] uint
#define PX_TSDF_ALLOC_BINDINGS 7
struct TsdfAllocPush {
  PX_FLOAT r[12];  // camera-to-world rotation rows (r[4*i..4*i+2]) and translation (r[3], r[7], r[11]) about the origin block
  PX_FLOAT fx, fy, cx, cy;
  PX_FLOAT trunc, max_depth, block_size;
  PX_UINT width, height, frame, cap_mask, max_blocks;
};

// tsdf_integrate, one thread per voxel of the listed blocks: Open3D's
// update (sdf = depth - z; skip sdf < -trunc; tsdf = min(1, sdf / trunc);
// running means with weight 1 per frame). Voxel i of a block is
// x + 8 * (y + 8 * z); arrays are [blocks * 512].
// bindings: 0 slot_block [cap] uint, 1 list [cap] uint, 2 block_key [max_blocks] uint,
// 3 depth [h*w] float, 4 color [h*w] vec3 (scalar; unused without colour),
// 5 tsdf, 6 weight, 7 red, 8 green, 9 blue
#define PX_TSDF_INTEGRATE_BINDINGS 10
struct TsdfIntegratePush {
  PX_FLOAT r[12];  // world(about the origin block)-to-camera rows and translation, as TsdfAllocPush
  PX_FLOAT fx, fy, cx, cy;
  PX_FLOAT trunc, max_depth, voxel;
  PX_UINT width, height, n_list, colored;
};

#ifdef __cplusplus
static_assert(sizeof(TsdfAllocPush) == 96);
static_assert(sizeof(TsdfIntegratePush) == 92);
static_assert(sizeof(VoxelKeyPush) == 40);
static_assert(sizeof(VoxelFlagPush) == 24);
static_assert(sizeof(VoxelCentroidPush) == 48);

// One invocation per point (voxel_*), per depth pixel (tsdf_alloc) or per
// voxel of the listed blocks (tsdf_integrate).
inline constexpr KernelDecl<VoxelKeyPush> kVoxelKeys{"points/voxel_keys", 0, {PX_VOXEL_WG, 1, 1}};
inline constexpr KernelDecl<VoxelFlagPush> kVoxelFlags{"points/voxel_flags", 0, {PX_VOXEL_WG, 1, 1}};
inline constexpr KernelDecl<VoxelCentroidPush> kVoxelCentroid{"points/voxel_centroid", 0, {PX_VOXEL_WG, 1, 1}};
inline constexpr KernelDecl<TsdfAllocPush> kTsdfAlloc{"points/tsdf_alloc", PX_TSDF_ALLOC_BINDINGS, {PX_TSDF_WG, 1, 1}};
inline constexpr KernelDecl<TsdfIntegratePush> kTsdfIntegrate{"points/tsdf_integrate", PX_TSDF_INTEGRATE_BINDINGS,
                                                             {PX_TSDF_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
