// engine/nerf: hash-grid NeRF (Instant-NGP style). Shared by GLSL and C++.
//
// Coordinates: the scene lives in the unit cube [0,1]^3 ("grid space") scaled
// by aabb_scale around its centre 0.5: the AABB is 0.5 +- aabb_scale / 2, and
// the hash encoding sees (p - aabb_min) / aabb_scale in [0,1]^3.
//
// Parameters: one float array `params` = [hash grid | MLP weights]. The grid
// part is level-major, each level `level_size[l]` entries of F = 2 floats; the
// MLP part holds five bias-free row-major matrices W[out][in]:
//   Wd1 64x32 (encoding -> density hidden, ReLU)
//   Wd2 16x64 (-> density features; feature 0 is log density, sigma = exp)
//   Wc1 64x32 (colour input [density features 16 | SH deg-4 of dir 16], ReLU)
//   Wc2 64x64 (ReLU)
//   Wc3  4x64 (-> rgb + one unused padding row, sigmoid)
#ifndef PX_NERF_INTERFACE_H
#define PX_NERF_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_NERF_LEVELS 16
#define PX_NERF_FEATURES 2
#define PX_NERF_ENC (PX_NERF_LEVELS * PX_NERF_FEATURES)  // 32
#define PX_NERF_HIDDEN 64
#define PX_NERF_DOUT 16
#define PX_NERF_SH 16
#define PX_NERF_CIN (PX_NERF_DOUT + PX_NERF_SH)  // 32
#define PX_NERF_COUT 4                           // rgb + padding

// Offsets of the five matrices inside the MLP part (floats).
#define PX_NERF_WD1 0
#define PX_NERF_WD2 (PX_NERF_WD1 + PX_NERF_HIDDEN * PX_NERF_ENC)
#define PX_NERF_WC1 (PX_NERF_WD2 + PX_NERF_DOUT * PX_NERF_HIDDEN)
#define PX_NERF_WC2 (PX_NERF_WC1 + PX_NERF_HIDDEN * PX_NERF_CIN)
#define PX_NERF_WC3 (PX_NERF_WC2 + PX_NERF_HIDDEN * PX_NERF_HIDDEN)
#define PX_NERF_MLP_PARAMS (PX_NERF_WC3 + PX_NERF_COUT * PX_NERF_HIDDEN)  // 9472

// Workgroup sizes.
#define PX_NERF_FIELD_WG 64
#define PX_NERF_RAY_WG 64
#define PX_NERF_ADAM_WG 256
#define PX_NERF_OCC_WG 256
#define PX_NERF_FMA_WG 64
#define PX_NERF_WGRAD_CHUNKS 64  // split-K partial sums per layer (one lane each), summed in fixed order
#define PX_NERF_MAX_CASCADES 8

// Specialization constant ids.
#define PX_NERF_SPEC_SAVE 0     // field_fwd: 1 = store activations for backward
#define PX_NERF_SPEC_PASS 1     // march: 0 = count samples per ray, 1 = write them
                                // occ_update: 0 = sample positions, 1 = EMA, 2 = bits
#define PX_NERF_SPEC_TRAIN 2    // march/composite: 1 = training rays (random pixels), 0 = camera rays;
                                // composite: 2 = count the samples each ray uses (compaction)
#define PX_NERF_SPEC_DET 3      // adam: 1 = grid gradients are int64 fixed point
#define PX_NERF_SPEC_DENSITY 4  // field_fwd: 1 = density only (occupancy update)
#define PX_NERF_SPEC_TILE 5     // wgrad: vec4 rows of outputs per tile (4, or 1 for Wc3)
#define PX_NERF_SPEC_EMA 6      // adam: 1 = also update the EMA of the weights
#define PX_NERF_SPEC_HALF 7     // field_fwd: read the hash grid's fp16 copy; adam: write it

// Fixed-point scale of deterministic hash-grid gradients (int64 atomics).
#define PX_NERF_FIXED_SCALE 4294967296.0

// Hash encoding geometry (per level); read by every kernel that encodes.
struct NerfGrid {
  PX_FLOAT scale[PX_NERF_LEVELS];       // Nmin * b^l - 1
  PX_UINT offset[PX_NERF_LEVELS];       // first entry of level l (entries of F floats)
  PX_UINT res[PX_NERF_LEVELS];          // vertices per axis = ceil(scale) + 2
  PX_UINT dense[PX_NERF_LEVELS];        // 1: index = x + y*res + z*res^2; 0: hashed
  PX_UINT size[PX_NERF_LEVELS];         // entries in level l (hashed: power of two)
  PX_FLOAT aabb_scale;
  PX_UINT n_entries;                    // total entries (params = 2 * n_entries + MLP)
  PX_UINT pad0 PX_ZERO, pad1 PX_ZERO;
};

// Cameras: pinhole with optional radial/tangential distortion; c2w rows in grid space.
struct NerfCamera {
  PX_FLOAT c2w[12];  // 3x4 row-major, camera axes x right, y up, -z forward (OpenGL)
  PX_FLOAT fx, fy, cx, cy;
  PX_FLOAT k1, k2, p1, p2;
  PX_UINT width, height, image_offset, pad PX_ZERO;  // image_offset: first pixel in `pixels`
};

// Field evaluation. Samples: [n] 2 x vec4 = (pos.xyz grid space, dt), (dir.xyz, t).
// Per-sample arrays reach the field kernels as storage-buffer bindings (on
// lavapipe SSBO loads are far cheaper than buffer-reference loads); each
// array stays under maxStorageBufferRange (cap <= 2^19 rows of 64 floats).
// field_fwd bindings: 0 NerfGrid, 1 params [n_params] float (hash part), 2 samples [cap] 2 x vec4
//   (pos grid space, dt), (dir, t), 3 out [cap] 4 floats raw (log density, rgb
//   logits) or [cap] float sigma (DENSITY), 4..8 SAVE rows enc [cap][32],
//   hd [cap][64], cin [cap][32], hc1 [cap][64], hc2 [cap][64], 9 (HALF) the
//   grid as packed fp16 pairs [n_entries] uint (one entry per 32-bit load).
#define PX_NERF_FWD_BINDINGS 10
// Weights are read by address (the MLP part of params): llvmpipe turns a load
// from a push-constant address + constant offset into one broadcast scalar
// load without the per-load bounds-check branches of an SSBO binding.
struct FieldPush {
  PX_ADDR count;    // [1] uint: n (read on device), or 0 to use n below
  PX_ADDR weights;  // [MLP_PARAMS] float: params + grid_floats
  PX_UINT n;        // capacity / count when `count` is 0
  PX_UINT grid_floats;  // offset of the MLP part in params
};

// field_bwd bindings: 0 NerfGrid, 1 samples, 2 d_raw [cap] vec4
//   dL/d(log density, rgb logits), 3 hd, 4 hc1, 5 hc2 (as above),
//   6 d_hd [cap][64], 7 d_dout [cap][16], 8 d_hc1 [cap][64], 9 d_hc2 [cap][64], 10 d_out [cap][4].
// Gradient accumulation is chosen at compile time: field_bwd (float CAS loop),
// field_bwd_atomic (float atomics), field_bwd_det (int64 fixed point).
#define PX_NERF_BWD_BINDINGS 11
struct FieldBwdPush {
  PX_ADDR grid_grad;  // [2 * n_entries] float, or int64 fixed point (DET)
  PX_ADDR count;      // [1] uint sample count
  PX_ADDR weights;    // [MLP_PARAMS] float: params + grid_floats
  PX_UINT cap;
  PX_UINT grid_floats;
};

// Weight gradients of one layer, dW = sum_s delta[s] (x) act[s], split-K.
// pass 0 bindings: 0 delta [cap][outs], 1 act [cap][ins], 2 partials [CHUNKS][MLP_PARAMS];
//   one group (CHUNKS lanes, lane = chunk of samples) per (4 * TILE) x 16 tile of dW.
// pass 1: grad [MLP_PARAMS] = scale * sum over chunks in fixed order (bindings unused).
struct WgradPush {
  PX_ADDR partials;  // [CHUNKS][MLP_PARAMS] float (pass 1)
  PX_ADDR grad;      // [MLP_PARAMS] float (pass 1 output)
  PX_ADDR count;     // [1] uint sample count
  PX_UINT outs, ins, w_offset;
  PX_UINT pass;      // 0 partial sums, 1 sum partials into grad
  PX_FLOAT scale;    // multiplies the summed gradient
  PX_UINT pad PX_ZERO;
};

// Ray marching. Training rays pick (image, pixel) from a PCG hash of (seed, ray).
// rays: [n_rays] uvec4 (sample offset, sample count, camera, pixel)
struct MarchPush {
  PX_ADDR cameras;   // [n_cameras] NerfCamera
  PX_ADDR occ_bits;  // [cascades * res^3 / 32] uint occupancy bits, or 0 = all occupied
  PX_ADDR rays;      // [n_rays] uvec4
  PX_ADDR samples;   // [cap] 2 x vec4
  PX_ADDR counts;    // [n_rays] uint: pass 0 writes counts, scanned in place (inclusive)
  PX_ADDR total;     // [1] uint: samples written, written by pass 1's last ray
  PX_UINT n_rays, n_cameras, seed, cap;
  PX_UINT occ_res, cascades, max_steps, first_pixel;  // camera rays: pixel = first_pixel + ray
  PX_FLOAT cone_angle, min_step, near, aabb_scale;
};

// Compositing. Training: loss and dL/draw per sample; render: colour + depth.
struct CompositePush {
  PX_ADDR rays;     // [n_rays] uvec4
  PX_ADDR samples;  // [cap] 2 x vec4
  PX_ADDR raw;      // [cap] vec4
  PX_ADDR d_raw;    // [cap] vec4 (train)
  PX_ADDR pixels;   // train: [all pixels] uint RGBA8; render: unused
  PX_ADDR dst;      // train: [n_rays] float loss; render: [2 n_rays] vec4 (rgb, depth), (opacity, -); COUNT: [n_rays] uint used
  PX_UINT n_rays, seed;
  PX_FLOAT grad_scale;  // dL/dC multiplier (1 / n_rays for a mean loss)
  PX_UINT loss;         // 0 L2, 1 Huber (delta 0.1)
  PX_FLOAT bg_r, bg_g, bg_b;
  PX_UINT random_bg;    // 1: random background per ray (RGBA data)
  // COUNT and render: [n_rays] 2 x vec4 (C, depth), (T, used as uint bits,
  // 1 once the ray stopped at T < 1e-4, -) per ray. carry_in = 1 starts each
  // ray from it (the rest of a ray after its prefix); non-null, it is left there.
  PX_ADDR carry;
  PX_UINT carry_in, pad PX_ZERO;
};

// Sample compaction (training): instant-ngp's batch counts the samples that
// compositing uses (up to transmittance 1e-4), not every marched one. A
// composite pass (TRAIN = 2) writes each ray's used count, the host scans it
// (inclusive), and compact copies the used prefix of every ray.
struct CompactPush {
  PX_ADDR src_rays;     // [n_rays] uvec4 marched (offset, count, camera, pixel)
  PX_ADDR src_samples;  // [marched cap] 2 x vec4
  PX_ADDR used;         // [n_rays] uint inclusive scan of used samples per ray
  PX_ADDR rays;         // [n_rays] uvec4 compacted (offset, count, camera, pixel)
  PX_ADDR samples;      // [cap] 2 x vec4
  PX_ADDR total;        // [1] uint samples kept (<= cap)
  PX_UINT n_rays, cap;
};

// Two-phase field evaluation (training's density pass, rendering): a ray
// marches some 3x more samples than compositing uses before T < 1e-4. split
// copies the first `prefix` samples of every ray into one segment (phase 0);
// after the field and a composite pass over them (carry out) it copies the
// rest of only the rays still open (phase 1), which composite continues
// (carry in). Pass 0 writes each ray's segment length into counts, the host
// scans it (inclusive), pass 1 copies. The result is that of one pass.
struct SplitPush {
  PX_ADDR src_rays;     // [n_rays] uvec4 marched (offset, count, camera, pixel)
  PX_ADDR src_samples;  // [marched cap] 2 x vec4
  PX_ADDR carry;        // [n_rays] 2 x vec4 after the prefix (phase 1 reads the stop flag, CompositePush)
  PX_ADDR counts;       // [n_rays] uint segment lengths, then their inclusive scan
  PX_ADDR rays;         // [n_rays] uvec4 segment (offset, count, camera, pixel)
  PX_ADDR samples;      // [marched cap] 2 x vec4 segment samples
  PX_ADDR total;        // [1] uint samples in the segments
  PX_UINT n_rays, prefix, phase, pad PX_ZERO;
};

// Occupancy grid: density per cell, EMA, and bits.
struct OccPush {
  PX_ADDR density;   // [cascades * res^3] float optical thickness (EMA)
  PX_ADDR bits;      // [cascades * res^3 / 32] uint
  PX_ADDR samples;   // [cascades * res^3] 2 x vec4 positions to evaluate (w: the cell)
  PX_ADDR values;    // [cascades * res^3] float sampled density
  PX_ADDR mean;      // [1] float sum of density (reduce output)
  PX_UINT res, cascades, seed, all;  // all: 1 = every cell, 0 = the sparse set (occ_update.comp)
  PX_FLOAT decay, min_step, threshold, pad PX_ZERO;
};

// Adam over [n] params; grid part [0, grid_floats) may be int64 fixed point.
struct NerfAdamPush {
  PX_ADDR params, grad_grid, grad_mlp;
  PX_ADDR mv;        // [n] vec2 (m, v): one load and one store per parameter
  PX_UINT n, grid_floats;
  PX_FLOAT c1, c2;   // MLP bias corrections 1 / (1 - beta^step), from the host
  PX_FLOAT lr, beta1, beta2, eps;
  PX_FLOAT grid_scale;  // multiplies the grid gradient
  PX_FLOAT l2;          // weight decay on MLP weights
  PX_ADDR ema;          // [n] float: e = (e * ema_a + p * ema_b) * ema_c after the step (EMA)
  PX_FLOAT ema_a, ema_b, ema_c, pad PX_ZERO;
  PX_ADDR half_grid;    // [grid_floats / 2] uint: packHalf2x16 of each entry after the step (HALF)
  PX_ADDR steps;        // [grid_floats / 2] uint: two u16 step counts (saturating) per uint
};

// Peak-FMA microkernel (bench): PX_NERF_FMA_WG threads per group, 8 vec4 chains each.
struct FmaPush {
  PX_ADDR dst;  // [threads] float
  PX_UINT iters;
  PX_FLOAT mul, add;
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(FmaPush) == 24);
static_assert(sizeof(NerfGrid) == 16 * 4 * 5 + 16);
static_assert(sizeof(NerfCamera) == 96);
static_assert(sizeof(FieldPush) == 24);
static_assert(sizeof(FieldBwdPush) == 32);
static_assert(sizeof(WgradPush) == 48);
static_assert(sizeof(MarchPush) == 96 && offsetof(MarchPush, n_rays) == 48);
static_assert(sizeof(CompositePush) == 96 && offsetof(CompositePush, n_rays) == 48 && offsetof(CompositePush, carry) == 80);
static_assert(sizeof(SplitPush) == 72);
static_assert(sizeof(CompactPush) == 56);
static_assert(sizeof(OccPush) == 72 && offsetof(OccPush, res) == 40);
static_assert(sizeof(NerfAdamPush) == 112 && offsetof(NerfAdamPush, ema) == 72);
static_assert(PX_NERF_MLP_PARAMS == 9472);

// One invocation per sample (field_*), per ray (march, split, compact,
// composite), per vec4 of parameters (adam, wgrad pass 1), per occupancy cell
// (occ_update passes 0-2; pass 3 per 32-cell word). wgrad pass 0: one group
// per dW tile.
inline constexpr KernelDecl<FieldPush> kFieldFwd{"nerf/field_fwd", PX_NERF_FWD_BINDINGS, {PX_NERF_FIELD_WG, 1, 1}};
inline constexpr KernelDecl<FieldBwdPush> kFieldBwd{"nerf/field_bwd", PX_NERF_BWD_BINDINGS, {PX_NERF_FIELD_WG, 1, 1}};
inline constexpr KernelDecl<FieldBwdPush> kFieldBwdAtomic{"nerf/field_bwd_atomic", PX_NERF_BWD_BINDINGS,
                                                          {PX_NERF_FIELD_WG, 1, 1}};
inline constexpr KernelDecl<FieldBwdPush> kFieldBwdDet{"nerf/field_bwd_det", PX_NERF_BWD_BINDINGS,
                                                       {PX_NERF_FIELD_WG, 1, 1}};
inline constexpr KernelDecl<WgradPush> kWgrad{"nerf/wgrad", 3, {PX_NERF_WGRAD_CHUNKS, 1, 1}};
inline constexpr KernelDecl<NerfAdamPush> kNerfAdam{"nerf/adam", 0, {PX_NERF_ADAM_WG, 1, 1}};
inline constexpr KernelDecl<MarchPush> kMarch{"nerf/march", 0, {PX_NERF_RAY_WG, 1, 1}};
inline constexpr KernelDecl<SplitPush> kSplit{"nerf/split", 0, {PX_NERF_RAY_WG, 1, 1}};
inline constexpr KernelDecl<CompactPush> kCompact{"nerf/compact", 0, {PX_NERF_RAY_WG, 1, 1}};
inline constexpr KernelDecl<CompositePush> kComposite{"nerf/composite", 1, {PX_NERF_RAY_WG, 1, 1}};
inline constexpr KernelDecl<OccPush> kOccUpdate{"nerf/occ_update", 0, {PX_NERF_OCC_WG, 1, 1}};
inline constexpr KernelDecl<FmaPush> kFmaPeak{"nerf/fma_peak", 0, {PX_NERF_FMA_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
