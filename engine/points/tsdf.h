#pragma once
// TSDF fusion of posed depth maps into hashed 8^3 voxel blocks (Curless &
// Levoy 1996; block hashing as Niessner et al. 2013 / Open3D's
// ScalableTSDFVolume), and mesh extraction, on CPU threads. The GPU volume
// (tsdf_gpu.h) integrates the same way and hands its blocks to this class
// for extraction.
#include <Eigen/Core>
#include <array>
#include <memory>
#include <span>
#include <vector>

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

// The input checks both volumes (CPU and GPU) make on a frame; throws
// px::Error naming the bad input.
void check_frame(const ImageF& depth, const ImageF* color, const Intrinsics& K);

class TsdfVolume {
 public:
  explicit TsdfVolume(const TsdfOptions& o);
  ~TsdfVolume();
  TsdfVolume(TsdfVolume&&) noexcept;
  TsdfVolume& operator=(TsdfVolume&&) noexcept;

  // depth: 1 channel, z-depth in metres along the camera's +z (OpenCV axes:
  // x right, y down); 0 or non-finite = no measurement. color: optional
  // 3+ channel image of the same size, [0,1]. cam_to_world: OpenCV camera.
  // Open3D's update: sdf = depth - z, tsdf = min(1, sdf / trunc) where
  // sdf >= -trunc, running weighted mean with weight 1 per frame.
  void integrate(const ImageF& depth, const ImageF* color, const Intrinsics& K,
                 const Eigen::Matrix4d& cam_to_world);

  // Zero level set as an indexed triangle mesh with per-vertex colours
  // and area-weighted vertex normals. Cubes with any
  // unobserved corner are skipped. Triangles face the observed (positive)
  // side; vertices on shared edges are shared, so closed surfaces come out
  // watertight.
  io::PointCloud extract_mesh() const;

  size_t block_count() const;
  const TsdfOptions& options() const;

  // Block access (8^3 voxels, voxel i = x + 8 * (y + 8 * z); block (bx, by,
  // bz) holds voxels [8 * b, 8 * b + 8) per axis, voxel g centred at
  // (g + 0.5) * voxel). set_block replaces or adds a block; rgb, when not
  // empty, is 3 planes of 512 and marks the volume coloured.
  void set_block(const Eigen::Vector3i& key, std::span<const float> tsdf, std::span<const float> weight,
                 std::span<const float> rgb);
  std::vector<Eigen::Vector3i> block_keys() const;  // sorted by z, y, x
  // Voxel g's values; false (and weight 0) when unobserved.
  bool voxel(const Eigen::Vector3i& g, float& tsdf, float& weight, Eigen::Vector3f& rgb) const;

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
