#include "points/fusion.h"

#include <filesystem>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "points/tsdf_gpu.h"

namespace px::points {

TsdfBackend tsdf_backend(const std::string& name, const std::string& option) {
  if (name == "cpu") return TsdfBackend::cpu;
  if (name == "gpu") return TsdfBackend::gpu;
  throw Error("invalid option " + option + ": '" + name + "' is not cpu or gpu");
}

const char* name_of(TsdfBackend b) { return b == TsdfBackend::gpu ? "gpu" : "cpu"; }

Tsdf::Tsdf(TsdfBackend backend, const TsdfOptions& o, gpu::Context* ctx) : backend_(backend) {
  if (backend == TsdfBackend::gpu)
    gpu_ = std::make_unique<TsdfVolumeGpu>(ctx ? *ctx : gpu::default_context(), o);
  else cpu_ = std::make_unique<TsdfVolume>(o);
}

Tsdf::~Tsdf() = default;

void Tsdf::integrate(const ImageF& depth, const ImageF* color, const Intrinsics& K,
                     const Eigen::Matrix4d& cam_to_world) {
  if (gpu_) gpu_->integrate(depth, color, K, cam_to_world);
  else cpu_->integrate(depth, color, K, cam_to_world);
}

size_t Tsdf::block_count() const { return gpu_ ? gpu_->block_count() : cpu_->block_count(); }

io::PointCloud Tsdf::extract_mesh() const { return gpu_ ? gpu_->extract_mesh() : cpu_->extract_mesh(); }

FuseResult fuse_depth_maps(const FuseOptions& o, gpu::Context* ctx,
                           const std::function<void(size_t, size_t, size_t)>& progress) {
  namespace fs = std::filesystem;
  auto depths = glob_paths(o.depth);
  std::vector<fs::path> colors;
  if (!o.color.empty()) {
    colors = glob_paths(o.color);
    if (colors.size() != depths.size())
      throw Error(strf("--color matches %zu files but --depth %zu", colors.size(), depths.size()));
  }
  ImageF first = io::read_image_f(depths[0].string());
  io::CameraSet cams = io::read_transforms_json(o.cameras);
  if (cams.views.empty()) fail(o.cameras, "frames: empty");
  // A depth file belongs to the frame whose file_path stem it starts with; else by order.
  auto view_of = [&](size_t i) -> const io::CameraView& {
    std::string st = depths[i].stem().string();
    const io::CameraView* best = nullptr;
    size_t best_len = 0;
    for (auto& v : cams.views) {
      std::string vs = fs::path(v.name).stem().string();
      if (!vs.empty() && st.rfind(vs, 0) == 0 && vs.size() > best_len) best = &v, best_len = vs.size();
    }
    if (best) return *best;
    if (cams.views.size() != depths.size())
      throw Error(o.cameras + ": cannot match " + depths[i].string() +
                  " to a frame by name, and the counts differ");
    return cams.views[i];
  };
  // io::Intrinsics put pixel centres at +0.5, the TSDF at integers; depth
  // maps may be stored at another resolution than the images.
  auto intrinsics = [&](const io::CameraView& v, const ImageF& d) {
    const io::Intrinsics& k = cams.of(v);
    double sx = double(d.width()) / k.width, sy = double(d.height()) / k.height;
    return Intrinsics{k.fx * sx, k.fy * sy, k.cx * sx - 0.5, k.cy * sy - 0.5};
  };
  for (auto& k : cams.intrinsics)
    if (k.dist.any()) {
      log::warn("fuse: %s has lens distortion; depth maps are treated as pinhole (undistort them first)",
                o.cameras.c_str());
      break;
    }
  Tsdf volume(o.backend, o.tsdf, ctx);
  FuseResult r;
  Timer t;
  for (size_t i = 0; i < depths.size(); ++i) {
    ImageF d = i == 0 ? first : io::read_image_f(depths[i].string());
    if (d.width() != first.width() || d.height() != first.height())
      fail(depths[i].string(), "size differs from the first depth map");
    if (o.depth_scale != 1)
      for (int y = 0; y < d.height(); ++y)
        for (int x = 0; x < d.width(); ++x) d.at(x, y) *= float(o.depth_scale);
    ImageF c;
    if (!colors.empty()) c = io::read_image_f(colors[i].string());
    const io::CameraView& v = view_of(i);
    volume.integrate(d, colors.empty() ? nullptr : &c, intrinsics(v, d), v.c2w);
    if (progress) progress(i + 1, depths.size(), volume.block_count());
  }
  r.frames = depths.size();
  r.integrate_ms = t.ms();
  r.mesh = volume.extract_mesh();
  r.extract_ms = t.ms() - r.integrate_ms;
  return r;
}

}  // namespace px::points
