// engine/calib kernels. Shared by GLSL and C++.
#ifndef PX_CALIB_INTERFACE_H
#define PX_CALIB_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_RECTIFY_WG_X 16
#define PX_RECTIFY_WG_Y 8

// Camera + rectification for calib/rectify, as floats in a small buffer.
#define PX_RECTIFY_RINV 0    // [9] R^T of the rectifying rotation, row-major
#define PX_RECTIFY_P 9       // [4] rectified fx, fy, cx, cy
#define PX_RECTIFY_K 13      // [4] source fx, fy, cx, cy
#define PX_RECTIFY_DIST 17   // [8] k1 k2 p1 p2 k3 k4 k5 k6
#define PX_RECTIFY_PARAMS 25

// Undistort + rectify in one pass: each output pixel computes its source
// position (the map is never stored) and samples the source bilinearly.
struct RectifyPush {
  PX_ADDR src;     // [src_h * src_w] float
  PX_ADDR dst;     // [dst_h * dst_w] float
  PX_ADDR params;  // [PX_RECTIFY_PARAMS] float
  PX_UINT src_w, src_h, dst_w, dst_h;
  PX_FLOAT border;  // value where the source falls outside the image
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(RectifyPush) == 48 && offsetof(RectifyPush, src_w) == 24 && offsetof(RectifyPush, border) == 40);

// One invocation per output pixel (2D).
inline constexpr KernelDecl<RectifyPush> kRectify{"calib/rectify", 0, {PX_RECTIFY_WG_X, PX_RECTIFY_WG_Y, 1}};
#endif
PX_SHADERIO_END
#endif
