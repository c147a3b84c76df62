#pragma once
// TSDF fusion of posed depth maps into hashed 8^3 voxel blocks (Curless &
// Levoy 1996; block hashing as Niessner et al. 2013 / Open3D's
// ScalableTSDFVolume), and mesh extraction. Runs on CPU threads; the GPU
// path is not written yet (see docs/architecture.md, "Point clouds").
#include <Eigen/Core>
#include <memory>

#include "core/image.h"
#include "io/point_cloud.h"

namespace px::points {

struct Intrinsics {
  double fx = 0, fy = 0, cx = 0, cy = 0;  // pinhole, pixels; pixel centres at integers
};

struct TsdfOptions {
  double voxel = 0.01;      // metres
  double trunc = 0;         // SDF truncation; 0 -> 4 * voxel
  double max_depth = 10.0;  // ignore depth beyond this
  void check() const;
};

class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfOptions& o);
  ~TsdfVolume();
  TsdfVolume(const TsdfVolume&) = delete;
  TsdfVolume& operator=(const TsdfVolume&) = delete;

  // depth: 1 channel, z-depth in metres along the camera's +z (OpenCV axes:
  // x right, y down); 0 or non-finite = no measurement. color: optional
  // 3+ channel image of the same size, [0,1]. cam_to_world: OpenCV camera.
  // Open3D's update: sdf = depth - z, tsdf = min(1, sdf / trunc) where
  // sdf >= -trunc, running weighted mean with weight 1 per frame.
  void integrate(const ImageF& depth, const ImageF* color, const Intrinsics& K, const Eigen::Matrix4d& cam_to_world);

  // Zero level set as an indexed triangle mesh with per-vertex colours
  // and area-weighted vertex normals. Cubes with any
  // unobserved corner are skipped. Triangles face the observed (positive)
  // side; vertices on shared edges are shared, so closed surfaces come out
  // watertight.
  io::PointCloud extract_mesh() const;

  size_t block_count() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Marching-cubes triangulation of one sign configuration (bit c set when
// corner c = x | y<<1 | z<<2 is inside, i.e. negative): triangles as
// triples of cube-edge ids 0-11 (edge axis = id / 4). Generated, not a
// copied table: each face's crossed edges are joined into segments (an
// ambiguous face separates its inside corners), segments close into loops,
// loops are fanned and oriented so their normal points outside.
const std::vector<std::array<int, 3>>& mc_triangles(int config);
// Corners of cube edge e.
std::pair<int, int> mc_edge(int e);

}  // namespace px::points
