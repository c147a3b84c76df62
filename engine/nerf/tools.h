#pragma once
// Higher-level NeRF tools on top of GpuField: mesh extraction, the demo
// stage and the benchmark.
#include <array>
#include <filesystem>
#include <string>
#include <vector>

#include "io/point_cloud.h"
#include "nerf/gpu_field.h"

namespace px::nerf {

struct Mesh {
  std::vector<std::array<float, 3>> vertices;  // grid space
  std::vector<std::array<float, 3>> normals;   // unit, outward (down the density gradient)
  std::vector<std::array<uint8_t, 3>> colors;
  std::vector<std::array<uint32_t, 3>> triangles;
  float density_min = 0, density_max = 0;  // over the sampled grid
};
// Marching tetrahedra (6 per cube) on sigma sampled at res^3 points over the
// AABB; vertex colours from the colour MLP looking along -normal. A
// threshold outside the sampled density range (no surface) is a px::Error
// that gives the range.
Mesh extract_mesh(GpuField& f, uint32_t res, float threshold);
// GpuField::render's depth (expected distance along each unit ray, grid
// units) to camera-space z in world units, the depth every other command
// writes (docs/formats.md): z = t / (s |(x_u, y_u, 1)|), with (x_u, y_u) the
// undistorted normalised coordinates of the pixel centre, as the ray
// generation computes them.
void ray_depth_to_camera_z(ImageF& depth, const NerfCamera& cam, float s);
// The mesh in world space (the model's world_to_grid undone) as a cloud with
// faces, colours and normals, for io::write_ply and the other mesh writers.
io::PointCloud mesh_to_world(const Mesh& m, const WorldToGrid& w2g);

// Centres of the occupied cells, in world space (each cascade's cells outside
// the next finer one): where the scene is, for orbit paths.
std::vector<Vec3> occupied_world_points(const Model& m);
// A pinhole looking from `eye` at `target` with `up` roughly up, all in world
// space (OpenGL axes, centred principal point, square pixels).
NerfCamera look_at(const Vec3& eye, const Vec3& target, const Vec3& up, float fx, uint32_t width,
                   uint32_t height);

// Demo stage: trains briefly (on dataset_dir, or the analytic two-sphere
// scene when it is empty), renders one held-out view into out_dir and
// returns its PSNR.
double run_demo(const std::string& dataset_dir, const std::filesystem::path& out_dir, int steps = 200);

struct BenchResult {
  double train_samples_per_s = 0, train_rays_per_s = 0, step_ms = 0;
  double render_rays_per_s = 0;
  double mlp_gflops_fwd = 0, mlp_gflops_bwd = 0, peak_gflops = 0;
  uint32_t samples_per_step = 0, steps = 0;
  std::vector<std::pair<std::string, double>> stage_ms;
  std::string device, limit;
};
// log2_table: hash-table size per level (19 is the default model; smaller
// tables make a quick check, not a comparable figure).
BenchResult run_bench(gpu::Context& ctx, uint32_t target_samples, int steps, uint32_t log2_table = 19);
// Peak FMA throughput of this device (GFLOP/s) from a register-only microkernel.
double peak_fma_gflops(gpu::Context& ctx);

}  // namespace px::nerf
