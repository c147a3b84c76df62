#pragma once
// Voxel downsample on the GPU (positions only): one key per point, the
// engine's stable radix sort, run heads by a flag pass and a scan, and one
// thread per occupied voxel averaging its run in sorted order. Same grid and
// output order as points::voxel_downsample; float arithmetic about the
// grid origin, so positions agree with the CPU path to ~1e-6 of the extent.
// On lavapipe the CPU path is faster (see docs/architecture.md); this is for
// real GPUs and large clouds.
#include "gpu/context.h"
#include "io/point_cloud.h"

namespace px::points {

// Positions of the occupied voxels' centroids. Throws when the grid needs
// more than 2^32 cells (use a larger voxel or the CPU path).
std::vector<Eigen::Vector3d> voxel_downsample_gpu(gpu::Context& ctx, const io::PointCloud& pc, double voxel);

}  // namespace px::points
