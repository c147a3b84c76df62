#include <catch2/catch.hpp>

#include <random>

#include "gpu/context.h"
#include "points/filters.h"
#include "points/voxel_gpu.h"

using namespace px;

TEST_CASE("GPU voxel downsample matches the CPU path on awkward sizes", "[points][gpu]") {
  auto& ctx = gpu::default_context();
  for (size_t n : {size_t(1), size_t(7), size_t(1023), size_t(65537)}) {
    INFO("n = " << n);
    std::mt19937 rng(static_cast<uint32_t>(n));
    std::uniform_real_distribution<double> u(-3, 5);
    io::PointCloud pc;
    // Offset like georeferenced data: the GPU works relative to the grid origin.
    for (size_t i = 0; i < n; ++i)
      pc.positions.push_back({512000 + u(rng), 4100000 + u(rng), 100 + 0.3 * u(rng)});
    io::PointCloud cpu = points::voxel_downsample(pc, 0.25);
    auto gpu_pts = points::voxel_downsample_gpu(ctx, pc, 0.25);
    REQUIRE(gpu_pts.size() == cpu.size());
    double worst = 0;
    for (size_t i = 0; i < cpu.size(); ++i) worst = std::max(worst, (gpu_pts[i] - cpu.positions[i]).norm());
    REQUIRE(worst < 1e-5);
    REQUIRE(points::voxel_downsample_gpu(ctx, pc, 0.25) == gpu_pts);  // bit-identical rerun
  }
}
