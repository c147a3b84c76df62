#pragma once
// TSDF fusion on the GPU: a hash of 8^3 voxel blocks (open addressing,
// atomicCompSwap on packed block keys), a block-allocation kernel over the
// depth pixels and an integration kernel over the blocks a frame touched,
// with the CPU volume's semantics (tsdf.h); kernels and layout in
// shaders/points/points_interface.h. Mesh extraction reads the blocks back
// into a TsdfVolume and runs its marching cubes (docs/architecture.md,
// "Point clouds", says why).
//
// Limits: keys cover +-1023 blocks in x and y and +-511 in z around the
// block of the first camera (+-82 m / 41 m at 1 cm voxels), and the block
// count is bounded by one binding per voxel array (65536 blocks on
// lavapipe); integrate() throws px::Error past either, and the volume is
// then unusable.
#include <memory>

#include "gpu/context.h"
#include "points/tsdf.h"

namespace px::points {

class TsdfVolumeGpu {
 public:
  TsdfVolumeGpu(gpu::Context& ctx, const TsdfOptions& o);
  ~TsdfVolumeGpu();
  TsdfVolumeGpu(const TsdfVolumeGpu&) = delete;
  TsdfVolumeGpu& operator=(const TsdfVolumeGpu&) = delete;

  // As TsdfVolume::integrate: two submits (allocate, then integrate).
  void integrate(const ImageF& depth, const ImageF* color, const Intrinsics& K,
                 const Eigen::Matrix4d& cam_to_world);
  size_t block_count() const;
  // The blocks as a CPU volume (same keys and voxel values).
  TsdfVolume download() const;
  io::PointCloud extract_mesh() const { return download().extract_mesh(); }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace px::points
