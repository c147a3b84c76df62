#include "points/voxel_gpu.h"

#include <cmath>

#include "core/error.h"
#include "core/log.h"
#include "gpu/buffer.h"
#include "gpu/primitives.h"
#include "gpu/radix_sort.h"
#include "gpu/stream.h"
#include "points/points_interface.h"

namespace px::points {

std::vector<Eigen::Vector3d> voxel_downsample_gpu(gpu::Context& ctx, const io::PointCloud& pc, double voxel) {
  check_option(voxel > 0 && std::isfinite(voxel), "voxel", "must be a positive size");
  io::PointCloud fin = pc.finite();
  auto [lo, hi] = fin.bounds();
  if (fin.empty()) return {};
  Eigen::Vector3d origin = lo - Eigen::Vector3d::Constant(voxel * 0.5);
  Eigen::Vector3d ext = ((hi - origin) / voxel).array().floor() + 1;
  if (ext.prod() > 4294967295.0)
    fail("voxel_downsample_gpu", strf("voxel %g needs more than 2^32 cells for this extent", voxel));
  uint32_t n = uint32_t(fin.size());
  if (fin.size() > 0xffffffffu) fail("voxel_downsample_gpu", "more than 2^32 points");
  std::vector<float> rel(3 * size_t(n));
  for (size_t i = 0; i < fin.size(); ++i)
    for (int k = 0; k < 3; ++k) rel[3 * i + size_t(k)] = float(fin.positions[i][k] - origin[k]);
  uint32_t bits = 1;
  while (bits < 32 && std::ldexp(1.0, int(bits)) < ext.prod()) ++bits;

  gpu::Buffer pos(ctx, 12ull * n), keys(ctx, 4ull * n), vals(ctx, 4ull * n), flags(ctx, 4ull * n),
      seg(ctx, 4ull * n), out(ctx, 12ull * n);
  pos.upload(rel);
  gpu::Stream s(ctx);
  s.stage("voxel keys");
  s.dispatch(ctx.kernel(shaderio::kVoxelKeys), n, {},
             shaderio::VoxelKeyPush{.pos = pos.address(),
                                    .keys = keys.address(),
                                    .vals = vals.address(),
                                    .inv_voxel = float(1.0 / voxel),
                                    .nx = uint32_t(ext.x()),
                                    .ny = uint32_t(ext.y()),
                                    .n = n});
  s.stage("sort");
  gpu::RadixSort sorter(ctx);
  sorter.sort(s, keys, &vals, n, false, bits);
  s.stage("runs");
  s.dispatch(ctx.kernel(shaderio::kVoxelFlags), n, {},
             shaderio::VoxelFlagPush{.keys = keys.address(), .flags = flags.address(), .n = n});
  gpu::Primitives prim(ctx);
  prim.scan(s, flags, seg, n, gpu::Scalar::u32, false);
  s.stage("centroids");
  s.dispatch(ctx.kernel(shaderio::kVoxelCentroid), n, {},
             shaderio::VoxelCentroidPush{.pos = pos.address(),
                                         .vals = vals.address(),
                                         .flags = flags.address(),
                                         .seg = seg.address(),
                                         .dst = out.address(),
                                         .n = n});
  s.submit_and_wait();
  uint32_t voxels = seg.download<uint32_t>(1, n - 1)[0] + flags.download<uint32_t>(1, n - 1)[0];
  std::vector<float> c = out.download<float>(3ull * voxels);
  std::vector<Eigen::Vector3d> res(voxels);
  for (uint32_t v = 0; v < voxels; ++v)
    res[v] = origin + Eigen::Vector3d(c[3 * v], c[3 * v + 1], c[3 * v + 2]);
  return res;
}

}  // namespace px::points
