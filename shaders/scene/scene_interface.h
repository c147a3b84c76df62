// engine/scene: the compute rasterizer. Shared by GLSL and C++.
//
// Per view: fill zbuf (+inf bits) and idbuf (~0); raster pass 0 writes the
// nearest camera-space z per raster sample with atomicMin on the float bits
// (positive floats order like uints); raster pass 1 writes the smallest
// triangle id whose z equals it; resolve shades each output pixel from its
// ss x ss raster samples and writes the exact ground truth of the centre one.
// With a projector, each batch first rasters the projector's view (pass 0 and
// 1 into its own zbuf/idbuf); resolve reads its triangle ids for shadows.
// All buffers are device addresses (no bindings).
#ifndef PX_SCENE_INTERFACE_H
#define PX_SCENE_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_SCENE_RASTER_WG 64   // triangles per raster workgroup
#define PX_SCENE_RESOLVE_WG 8   // resolve workgroup is 8 x 8 output pixels
#define PX_SCENE_MAX_LIGHTS 4
#define PX_SCENE_NO_TRI 0xffffffffu
#define PX_SCENE_NO_PROJECTOR 0xffffffffu

// Material types (scene::MaterialType).
#define PX_MAT_CONSTANT 0
#define PX_MAT_TEXTURE 1
#define PX_MAT_CHECKER 2
#define PX_MAT_NOISE 3
#define PX_MAT_BRICKS 4
#define PX_MAT_SPECKLE 5

// Background types.
#define PX_BG_COLOR 0
#define PX_BG_TRANSPARENT 1
#define PX_BG_GRADIENT 2

// Buffer layouts (std430):
//   verts     [2 * nverts] vec4: (x, y, z, u), (nx, ny, nz, v), world space
//   tris      [ntris] uvec4: (i0, i1, i2, material << 16 | instance)
//   materials [nmat] 4 x vec4: (r, g, b, _), (r2, g2, b2, _), (scale, detail, _, _), uvec4 (type, texture, _, _)
//   tex_info  [ntex] uvec4: (first texel, width, height, _); texels: [..] uint RGBA8
//   env       vec4 ambient, vec4 (bg rgb, type), vec4 (bg2 rgb, nlights), 4 x (vec4 dir, vec4 colour),
//             vec4 projector colour
//   views     [nviews] ViewParams (+ the projector's: opts.z = 1 when it has a pattern)
//   pattern   [pw * ph] float; pidbuf [pw * ph] uint: the projector's triangle ids
//   zbuf, idbuf [rw * rh] uint; color [w * h] vec4; geom [w * h] vec4 (normal, z); inst [w * h] uint

// One view. Rows of 3x4 matrices; the raster camera is a pinhole sampled at
// raster pixel centres (ss x the output grid, larger when distorted).
struct ViewParams {
  PX_FLOAT w2c[12];   // world -> camera (OpenCV), row-major 3x4
  PX_FLOAT c2w[12];   // camera -> world
  PX_FLOAT k[4];      // fx fy cx cy, output pixels (centres at integer + 0.5)
  PX_FLOAT dist[4];   // k1 k2 p1 p2
  PX_FLOAT rk[4];     // raster fx fy cx cy, raster pixels
  PX_FLOAT misc[4];   // k3, znear, _, _
  PX_UINT size[4];    // output w, h, raster w, h
  PX_UINT opts[4];    // ss, distorted, has pattern (projector), _
};

struct RasterPush {
  PX_ADDR verts;
  PX_ADDR tris;
  PX_ADDR views;
  PX_ADDR zbuf;
  PX_ADDR idbuf;
  PX_UINT ntris;
  PX_UINT view;
  PX_UINT pass;  // 0 depth, 1 triangle id
  PX_UINT pad PX_ZERO;
};

struct ResolvePush {
  PX_ADDR verts;
  PX_ADDR tris;
  PX_ADDR views;
  PX_ADDR zbuf;
  PX_ADDR idbuf;
  PX_ADDR materials;
  PX_ADDR tex_info;
  PX_ADDR texels;
  PX_ADDR env;
  PX_ADDR color;
  PX_ADDR geom;
  PX_ADDR inst;
  PX_ADDR pidbuf;
  PX_ADDR pattern;
  PX_UINT view;
  PX_UINT projector;  // its index in views, or PX_SCENE_NO_PROJECTOR
};

#ifdef __cplusplus
static_assert(sizeof(ViewParams) == 192);
static_assert(sizeof(RasterPush) == 56 && offsetof(RasterPush, ntris) == 40);
static_assert(sizeof(ResolvePush) == 120 && offsetof(ResolvePush, view) == 112);

// raster: one invocation per triangle; resolve: one per output pixel (2D).
inline constexpr KernelDecl<RasterPush> kRaster{"scene/raster", 0, {PX_SCENE_RASTER_WG, 1, 1}};
inline constexpr KernelDecl<ResolvePush> kResolve{"scene/resolve", 0, {PX_SCENE_RESOLVE_WG, PX_SCENE_RESOLVE_WG, 1}};
#endif
PX_SHADERIO_END
#endif
