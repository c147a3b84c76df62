#pragma once
// Depth-map fusion: one TSDF interface over the CPU volume (tsdf.h) and the
// GPU one (tsdf_gpu.h), and `points fuse` as an engine function (posed depth
// maps of a transforms.json -> a coloured mesh).
#include <Eigen/Core>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>

#include "core/image.h"
#include "gpu/context.h"
#include "io/point_cloud.h"
#include "points/tsdf.h"

namespace px::points {

enum class TsdfBackend { cpu, gpu };
// "cpu" / "gpu"; throws px::Error naming `option` otherwise.
TsdfBackend tsdf_backend(const std::string& name, const std::string& option = "--backend");
const char* name_of(TsdfBackend b);

class TsdfVolumeGpu;

// A TSDF volume on either backend (both check their input with check_frame).
class Tsdf {
 public:
  // ctx: the GPU backend's context (the default one when null).
  Tsdf(TsdfBackend backend, const TsdfOptions& o, gpu::Context* ctx = nullptr);
  ~Tsdf();
  Tsdf(const Tsdf&) = delete;
  Tsdf& operator=(const Tsdf&) = delete;

  void integrate(const ImageF& depth, const ImageF* color, const Intrinsics& K,
                 const Eigen::Matrix4d& cam_to_world);
  size_t block_count() const;
  io::PointCloud extract_mesh() const;
  TsdfBackend backend() const { return backend_; }

 private:
  TsdfBackend backend_;
  std::unique_ptr<TsdfVolume> cpu_;
  std::unique_ptr<TsdfVolumeGpu> gpu_;
};

struct FuseOptions {
  std::string depth;       // depth maps, a glob ('DIR/*.exr'); z-depth, 0 = none
  std::string color;       // optional colour images, a glob matched by order
  std::string cameras;     // transforms.json: intrinsics and camera-to-world poses
  double depth_scale = 1;  // stored depth * this = scene units
  TsdfOptions tsdf;
  TsdfBackend backend = TsdfBackend::cpu;
};

struct FuseResult {
  io::PointCloud mesh;
  size_t frames = 0;
  double integrate_ms = 0, extract_ms = 0;
};

// Reads and matches the frames (a depth file belongs to the frame whose
// file_path stem it starts with, else by order), integrates them and extracts
// the mesh. progress(frames done, frames, blocks) after each frame.
FuseResult fuse_depth_maps(const FuseOptions& o, gpu::Context* ctx = nullptr,
                           const std::function<void(size_t, size_t, size_t)>& progress = {});

}  // namespace px::points
