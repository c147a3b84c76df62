#pragma once
// The Vulkan compute renderer (shaders/scene): exact per-pixel ground truth
// (metric z, normals, instance ids) and supersampled Lambert colour, lit by
// an optional pattern projector with shadows (scene::Projector).
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <vector>

#include "core/image.h"
#include "gpu/buffer.h"
#include "io/cameras.h"
#include "scene/scene.h"

namespace px::gpu {
class Context;
}

namespace px::scene {

struct ViewImages {
  ImageF color;       // RGBA, straight alpha, 0..1 (alpha = coverage; 1 unless transparent)
  ImageF depth;       // camera-space z in metres, 0 = background
  ImageF normal;      // world-space unit normal facing the camera, 0 = background
  ImageU16 instance;  // 1-based object index, 0 = background
};

class Renderer {
 public:
  Renderer(gpu::Context& ctx, const Scene& scene);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders views sharing intrinsics `k`; c2w in OpenCV axes. ss: odd colour
  // supersampling 1, 3 or 5 (0 = the scene's setting rounded up to odd).
  std::vector<ViewImages> render(const io::Intrinsics& k, const std::vector<Eigen::Matrix4d>& c2w,
                                 int ss = 0);

  // Replaces the scene's projector for later renders (nullopt: none). Swapping
  // patterns between renders costs one upload.
  void set_projector(const std::optional<Projector>& p);

  double gpu_ms() const { return gpu_ms_; }  // GPU time of the last render()
  size_t triangles() const { return ntris_; }

 private:
  gpu::Context& ctx_;
  const Scene& scene_;
  gpu::Buffer verts_, tris_, materials_, tex_info_, texels_, env_, pattern_;
  std::optional<Projector> projector_;  // pattern_ holds its pattern
  size_t ntris_ = 0;
  double gpu_ms_ = 0, raster_ms_ = 0, resolve_ms_ = 0;
};

}  // namespace px::scene
