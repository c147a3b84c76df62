// Push constants shared by engine/view/frame.cpp and shaders/view/*.comp.
#ifndef PX_VIEW_INTERFACE_H
#define PX_VIEW_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_VIEW_WG 256
#define PX_VIEW_WG2 16
#define PX_VIEW_EMPTY 0xffffffffu  // depth key of a pixel no point reached
// points_*: 1 = the arrays through bindings (pos, depth; points_color also
// rgba, color),
// else device addresses; lavapipe reads bindings faster on some hosts
// (gpu::prefer_bindings).
#define PX_SPEC_VIEW_BIND 0

// points_depth / points_color, one invocation per point: world -> camera
// (OpenCV axes), pinhole projection, pixel (floor(u), floor(v)) (centres at
// integer + 0.5) and a size x size square around it. points_depth keeps the
// nearest depth per pixel (atomicMin of a log-depth key, view_depth_key);
// points_color writes the colour of the point whose key won.
struct ViewPointsPush {
  PX_ADDR pos;    // [n] vec3 (scalar layout), relative to the layer's origin
  PX_ADDR rgba;   // [n] uint, RGBA8 (r in the low byte)
  PX_ADDR depth;  // [w*h] uint, float bits of z
  PX_ADDR color;  // [w*h] uint
  PX_FLOAT r[12];  // world-to-camera rotation rows r[4i..4i+2], translation r[3], r[7], r[11]
  PX_FLOAT fx, fy, cx, cy;
  PX_UINT width, height, n, size;
  PX_UINT first;  // binding variant: the layer's first point in pos / rgba
  PX_UINT pad PX_ZERO;
};

// compose, one invocation per output pixel: the render-resolution layers
// (splat colour and depth, point depth and colour; null addresses when
// absent) resampled nearest to the output size, points in front of splats,
// packed RGBA8 (or BGRA8 with bgra) into dst. depth_mode: the nearer of
// the two depths instead, near (blue) to far (red) on the viewer's ramp,
// background where neither covers the pixel.
struct ViewComposePush {
  PX_ADDR splat_color;  // [rw*rh] vec4, background composited
  PX_ADDR splat_depth;  // [rw*rh] float, sum of w z
  PX_ADDR pt_depth;     // [rw*rh] uint
  PX_ADDR pt_color;     // [rw*rh] uint
  PX_ADDR dst;          // [w*h] uint
  PX_FLOAT bg[3];
  PX_UINT rw, rh, w, h, bgra, depth_mode;
  PX_FLOAT near, far;
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(ViewPointsPush) == 120);
static_assert(sizeof(ViewComposePush) == 88);

inline constexpr KernelDecl<ViewPointsPush> kViewPointsDepth{"view/points_depth", 2, {PX_VIEW_WG, 1, 1}};
inline constexpr KernelDecl<ViewPointsPush> kViewPointsColor{"view/points_color", 4, {PX_VIEW_WG, 1, 1}};
inline constexpr KernelDecl<ViewComposePush> kViewCompose{"view/compose", 0, {PX_VIEW_WG2, PX_VIEW_WG2, 1}};
#endif
PX_SHADERIO_END
#endif
