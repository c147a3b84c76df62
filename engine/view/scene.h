#pragma once
// What the viewer shows: layers read from files, and the frame renderer that
// draws the visible ones for a camera into an RGBA8 image on the GPU.
//
// Splat layers (3DGS PLY) are drawn by splat::Renderer, the renderer of
// `splat render`, merged into one model; point layers (clouds, mesh
// vertices, the frustums and sparse points of camera sets) by a z-buffered
// point pass (shaders/view). A compose pass puts points in front of splats
// where they are nearer than the splats' expected depth and resamples the
// render resolution (reduced while moving) to the output. A NeRF layer
// (nerf::GpuField, the renderer of `nerf render`) stands in for the splats
// when no splat layer is visible.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "gpu/buffer.h"
#include "io/point_cloud.h"
#include "splat/model.h"
#include "splat/renderer.h"

namespace px::gpu {
class Context;
}
namespace px::nerf {
struct Model;
class GpuField;
}  // namespace px::nerf

namespace px::view {

enum class ColorBy { rgb, height, intensity, normal, white };

struct Layer {
  enum class Kind { splats, points, cameras, nerf };
  Kind kind = Kind::points;
  std::string name;  // file name
  bool visible = true;
  // splats
  splat::Model model;
  // nerf (.pxnerf): drawn by nerf::GpuField::render, the renderer of `nerf render`
  std::shared_ptr<const nerf::Model> nerf;
  // points: positions relative to the scene origin; colours by mode.
  std::vector<Eigen::Vector3f> pos;
  std::vector<Eigen::Vector3f> rgb;      // empty: none
  std::vector<float> intensity;          // empty: none
  std::vector<Eigen::Vector3f> normals;  // empty: none
  ColorBy color_by = ColorBy::rgb;
  uint32_t point_size = 1;
  // cameras (their points are the frustums' edges and the sparse points)
  std::vector<splat::Camera> cameras;
  std::vector<std::string> camera_names;
  bool dirty = true;  // GPU copy stale

  // Packed RGBA8 per point for the current colouring (height along `up`).
  std::vector<uint32_t> colors(const std::array<float, 3>& up) const;
};

// Reads one file or folder as a layer: a PLY with 3DGS properties (f_dc_0,
// opacity) or a .splat (antimatter15) is splats, other PLY/PCD/LAS/E57 are points (a mesh's vertices);
// a .pxnerf is a NeRF; transforms*.json or a COLMAP model folder (or dataset folder with
// sparse/) is a camera set. px::Error naming the file on bad input.
// `origin` is subtracted from clouds' coordinates (the scene origin).
Layer load_layer(const std::string& path, Eigen::Vector3d& origin, bool& origin_set);

struct Bounds {
  std::array<float, 3> centre = {0, 0, 0};
  float radius = 1;
};
// Robust centre and radius of the visible layers (splat means, points, camera centres).
Bounds scene_bounds(const std::vector<Layer>& layers);

struct FrameOptions {
  std::array<float, 3> background = {0, 0, 0};
  uint32_t sh_degree = 3;
  bool bgra = false;  // output byte order B G R A (the swapchain's usual format)
  // Render mode depth: camera depth from depth_near (blue) to depth_far (red).
  bool depth = false;
  float depth_near = 0, depth_far = 1;
  std::array<float, 3> up = {0, 0, 1};
};

struct FrameTimes {
  double splat_ms = 0, points_ms = 0, total_ms = 0;
};

class FrameRenderer {
 public:
  explicit FrameRenderer(gpu::Context& ctx);
  ~FrameRenderer();
  // Uploads what changed (layer visibility, colouring, models).
  void sync(std::vector<Layer>& layers, const FrameOptions& o);
  // Draws the visible layers as seen by `cam` (its size is the render
  // resolution) into out_w x out_h packed RGBA8 pixels (output()).
  void render(const splat::Camera& cam, const FrameOptions& o, uint32_t out_w, uint32_t out_h);
  const gpu::Buffer& output() const { return out_; }
  uint32_t width() const { return out_w_; }
  uint32_t height() const { return out_h_; }
  // The last frame as RGB8 (host copy).
  ImageU8 download_rgb(bool bgra) const;
  const FrameTimes& times() const { return times_; }
  size_t splats() const;
  size_t points() const { return n_points_; }

 private:
  gpu::Context& ctx_;
  std::unique_ptr<splat::Renderer> splats_;
  std::unique_ptr<nerf::GpuField> field_;  // the first visible NeRF layer (drawn where no splats are)
  double nerf_scale_ = 1;                  // world_to_grid.s: NeRF depth to world units
  gpu::Buffer nerf_color_, nerf_depth_;
  gpu::Buffer pos_, rgba_, depth_, color_, out_;
  struct Range {
    uint32_t first, count, size;
  };
  std::vector<Range> ranges_;  // visible point layers in pos_/rgba_
  size_t n_points_ = 0;
  uint32_t out_w_ = 0, out_h_ = 0;
  FrameTimes times_;
};

}  // namespace px::view

namespace px::view {
// The camera as a one-frame transforms.json (the file `splat render
// --cameras` and `view --camera` read), in world coordinates (origin added back).
void write_camera_json(const std::string& path, const splat::Camera& cam, const Eigen::Vector3d& origin);
// A camera path (frames view_000, view_001, ...) in the same format: `splat
// render --cameras` / `nerf render --cameras` replay it offscreen.
void write_camera_path(const std::string& path, const std::vector<splat::Camera>& cams,
                       const Eigen::Vector3d& origin);
// The first camera of a transforms.json, moved into the scene frame (origin
// subtracted), intrinsics scaled to width x height when > 0.
splat::Camera read_camera_json(const std::string& path, const Eigen::Vector3d& origin, int width = 0,
                               int height = 0);
// A camera's intrinsics scaled to w x h.
splat::Camera scaled(const splat::Camera& cam, int w, int h);
}  // namespace px::view
