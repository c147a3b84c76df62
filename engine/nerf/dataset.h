#pragma once
// NeRF datasets through the shared camera loaders (io/cameras.h):
// NeRF-synthetic and instant-ngp transforms.json (fl_x/fl_y, cx/cy, w/h,
// k1/k2/p1/p2 distortion, aabb_scale, scale, offset) or a COLMAP model, with
// cameras mapped to grid space (p' = p * scale + offset, instant-ngp's
// defaults 0.33 and 0.5 when absent; OpenGL camera axes). Distortion stays on
// the camera: the ray generator models it.
#include <string>
#include <vector>

#include "core/image.h"
#include "nerf/nerf_interface.h"

namespace px::nerf {

struct Dataset {
  std::vector<NerfCamera> cameras;  // image_offset = first pixel of each image in `pixels`
  std::vector<std::string> files;
  std::vector<uint32_t> pixels;     // RGBA8 packed, all images back to back (empty if !load_images)
  float aabb_scale = 1.f;
  float scale = 0.33f;
  float offset[3] = {0.5f, 0.5f, 0.5f};
  bool has_alpha = false;
};

// Reads DIR/transforms_<split>.json, or DIR/transforms.json when split is "" or
// that file is absent; else a COLMAP model in DIR/sparse/0 (or DIR/sparse),
// images by name under DIR/images (or DIR), sorted by name with every 8th
// (from the first) as "val"/"test", the rest "train", all for "" (as splat).
// `downscale` (1, 2, 4, ...) shrinks images and intrinsics.
Dataset load_dataset(const std::string& dir, const std::string& split, bool load_images = true, int downscale = 1);
// Only the cameras of a transforms file (for `nerf render`), sized w x h if non-zero.
Dataset load_cameras(const std::string& json_path, int width = 0, int height = 0);

// RGBA8 packing used on the GPU (unpackUnorm4x8 order).
inline uint32_t pack_rgba(uint8_t r, uint8_t g, uint8_t b, uint8_t a) {
  return uint32_t(r) | uint32_t(g) << 8 | uint32_t(b) << 16 | uint32_t(a) << 24;
}

}  // namespace px::nerf
