// engine/active kernels: per-pixel structured-light and iToF work, one pixel
// per thread. Shared by GLSL and C++. Per-pixel arrays are storage-buffer
// bindings (on lavapipe about 5x faster to load than device addresses), so
// each array stays within maxStorageBufferRange (128 MiB on lavapipe).
#ifndef PX_ACTIVE_INTERFACE_H
#define PX_ACTIVE_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_ACTIVE_WG 256

// sl_decode: decode, Gray unwrap and, by flags, depth and height, fused.
// CPU references: active::decode, depth_from_phase, height_from_phase.
//   binding 0 captures  [n * (steps + bits)] float, pixel-major (a pixel's captures adjacent)
//   binding 1 phase     [n] vec4: wrapped [0, 2 pi), unwrapped (NaN invalid), modulation, offset
//   binding 2 reference [n] float: the reference plane's unwrapped phase (PX_SL_HEIGHT)
//   binding 3 geometry  [n] vec2: depth (PX_SL_DEPTH), height (PX_SL_HEIGHT); NaN where off or undefined
//   binding 4 params    [PX_SL_PARAMS] float, offsets below
#define PX_SL_DEPTH 1u
#define PX_SL_HEIGHT 2u
#define PX_SL_CAM 0      // [4] camera fx fy cx cy (pixel centres at integers)
#define PX_SL_DIST 4     // [8] k1 k2 p1 p2 k3 k4 k5 k6
#define PX_SL_R 12       // [9] camera -> projector rotation, row-major
#define PX_SL_T 21       // [3] camera -> projector translation
#define PX_SL_PROJ 24    // [2] projector fx, cx
#define PX_SL_PLANE 26   // [3] reference plane L, d, f0
#define PX_SL_PDIST 29   // [8] projector k1 k2 p1 p2 k3 k4 k5 k6 (all 0: columns are planes)
#define PX_SL_PARAMS 37
struct SlDecodePush {
  PX_UINT n;
  PX_UINT width;
  PX_UINT steps;
  PX_UINT bits;
  PX_FLOAT min_modulation;
  PX_FLOAT period;
  PX_UINT flags;  // PX_SL_DEPTH | PX_SL_HEIGHT
  PX_UINT first;  // image index of the chunk's pixel 0 (the host cuts large images into row chunks)
};

// tof_decode: 4-phase demodulation of one or two frequencies, dual-frequency
// unwrapping and the amplitude mask, fused. CPU references: demodulate4,
// unwrap_dual, mask_low_amplitude.
//   binding 0 q     [freqs * n] vec4: (Q0, Q90, Q180, Q270), frequency-major
//   binding 1 frame [n] vec4: the first frequency's phase, amplitude, offset, wrapped depth
//   binding 2 depth [n] float: unwrapped (two frequencies) or wrapped depth, NaN where masked
struct TofDecodePush {
  PX_UINT n;
  PX_UINT freqs;        // 1 or 2
  PX_FLOAT scale1;      // c / (4 pi f1): metres per radian
  PX_FLOAT scale2;
  PX_FLOAT r1;          // unambiguous ranges c / (2 f)
  PX_FLOAT r2;
  PX_FLOAT range;       // combined range
  PX_FLOAT min_amplitude;
};

// tof_flying: the flying-pixel filter. CPU reference: filter_flying_pixels.
// Large frames run in row chunks: `in` holds rows [y0, y0 + in_rows) of the
// image (a one-row halo around the chunk's own rows where the image has
// them), and the kernel writes out_rows rows starting at in-row out_first.
//   binding 0 in [in_rows * w] float; binding 1 out [out_rows * w] float;
//   binding 2 [1] uint: pixels removed (added to)
struct TofFlyingPush {
  PX_UINT width;
  PX_UINT height;     // of the whole image (its borders)
  PX_FLOAT abs_m;
  PX_FLOAT rel;
  PX_UINT y0;         // image row of in-row 0
  PX_UINT in_rows;
  PX_UINT out_first;  // in-row of out-row 0
  PX_UINT out_rows;
};

#ifdef __cplusplus
static_assert(sizeof(SlDecodePush) == 32);
static_assert(sizeof(TofDecodePush) == 32);
static_assert(sizeof(TofFlyingPush) == 32);

// One invocation per pixel.
inline constexpr KernelDecl<SlDecodePush> kSlDecode{"active/sl_decode", 5, {PX_ACTIVE_WG, 1, 1}};
inline constexpr KernelDecl<TofDecodePush> kTofDecode{"active/tof_decode", 3, {PX_ACTIVE_WG, 1, 1}};
inline constexpr KernelDecl<TofFlyingPush> kTofFlying{"active/tof_flying", 3, {PX_ACTIVE_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
