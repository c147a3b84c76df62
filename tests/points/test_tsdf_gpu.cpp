#include <catch2/catch.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "gpu/context.h"
#include "points/kdtree.h"
#include "points/tsdf_gpu.h"

using namespace px;

namespace {

// A sphere on a floor, rendered analytically (z-depth, colour by surface).
struct Scene {
  // Off the voxel lattice and off-axis cameras: a scene symmetric about
  // voxel centres puts many projections exactly on pixel-rounding ties,
  // which float (GPU) and double (CPU) break differently.
  Eigen::Vector3d c{0.1037, -0.0531, 0.0123};
  double r = 0.5, floor_z = -0.55;
  // Distance from p to the true surface (sphere or floor, whichever is nearer).
  double distance(const Eigen::Vector3d& p) const {
    return std::min(std::abs((p - c).norm() - r), std::abs(p.z() - floor_z));
  }
};

struct View {
  ImageF depth, color;
  Eigen::Matrix4d T;
};

std::vector<View> render(const Scene& sc, const points::Intrinsics& K, int W, int H) {
  std::vector<View> views;
  for (int i = 0; i < 8; ++i) {
    double a = i * M_PI / 4 + 0.13;
    Eigen::Vector3d eye = sc.c + 1.6 * Eigen::Vector3d(std::cos(a), std::sin(a), 0.2 + 0.3 * (i % 2));
    Eigen::Vector3d z = (sc.c - eye).normalized(), x = z.cross(Eigen::Vector3d::UnitZ()).normalized(),
                    y = z.cross(x);
    View v{ImageF(W, H, 1), ImageF(W, H, 3), Eigen::Matrix4d::Identity()};
    v.T.block<3, 1>(0, 0) = x, v.T.block<3, 1>(0, 1) = y, v.T.block<3, 1>(0, 2) = z,
                       v.T.block<3, 1>(0, 3) = eye;
    for (int py = 0; py < H; ++py)
      for (int px_ = 0; px_ < W; ++px_) {
        Eigen::Vector3d ray =
            x * ((px_ - K.cx) / K.fx) + y * ((py - K.cy) / K.fy) + z;  // unit camera z: t is z-depth
        Eigen::Vector3d oc = eye - sc.c;
        double a = ray.squaredNorm(), b = 2 * ray.dot(oc), cc = oc.squaredNorm() - sc.r * sc.r,
               disc = b * b - 4 * a * cc;
        double ts = disc > 0 ? (-b - std::sqrt(disc)) / (2 * a) : 1e30;
        double tf = ray.z() < 0 ? (sc.floor_z - eye.z()) / ray.z() : 1e30;
        double t = std::min(ts, tf);
        v.depth.at(px_, py) = t < 2.6 ? float(t) : 0.f;
        float red = ts < tf ? 0.8f : 0.2f;
        v.color.at(px_, py, 0) = red, v.color.at(px_, py, 1) = 0.4f,
                            v.color.at(px_, py, 2) = float(py) / float(H);
      }
    views.push_back(std::move(v));
  }
  return views;
}

}  // namespace

TEST_CASE("GPU TSDF matches the CPU volume and fuses onto the true surface", "[points][tsdf][gpu]") {
  auto& ctx = gpu::default_context();
  Scene sc;
  const int W = 97, H = 71;  // awkward sizes: not multiples of the workgroup
  points::Intrinsics K{70, 71, (W - 1) / 2.0 + 0.23, (H - 1) / 2.0 - 0.17};
  auto views = render(sc, K, W, H);
  points::TsdfOptions o;
  o.voxel = 0.02;
  o.max_depth = 2.5;
  points::TsdfVolume cpu(o);
  points::TsdfVolumeGpu gpu(ctx, o);
  for (auto& v : views) {
    cpu.integrate(v.depth, &v.color, K, v.T);
    gpu.integrate(v.depth, &v.color, K, v.T);
  }
  points::TsdfVolume back = gpu.download();
  REQUIRE(gpu.block_count() == cpu.block_count());
  REQUIRE(back.block_keys() == cpu.block_keys());

  // Voxels: float (GPU) against double (CPU) projection; a voxel whose pixel
  // rounds differently may disagree, so a tiny share is allowed to.
  size_t observed = 0, differ = 0;
  double worst = 0;
  for (auto& k : cpu.block_keys())
    for (int i = 0; i < 512; ++i) {
      Eigen::Vector3i g = 8 * k + Eigen::Vector3i(i % 8, (i / 8) % 8, i / 64);
      float t0, w0, t1, w1;
      Eigen::Vector3f c0, c1;
      bool a = cpu.voxel(g, t0, w0, c0), b = back.voxel(g, t1, w1, c1);
      if (!a && !b) continue;
      ++observed;
      if (a != b || w0 != w1 || std::abs(t0 - t1) > 1e-4f || (c0 - c1).norm() > 1e-4f) {
        ++differ;
      } else worst = std::max(worst, double(std::abs(t0 - t1)));
    }
  INFO("observed " << observed << ", differing " << differ << ", worst agreeing |dtsdf| " << worst);
  REQUIRE(observed > 20000);
  REQUIRE(differ <= observed / 1000);

  io::PointCloud mc = cpu.extract_mesh(), mg = gpu.extract_mesh();
  REQUIRE(mg.has_colors());
  REQUIRE(mg.triangles.size() > 3000);
  REQUIRE(std::abs(double(mg.triangles.size()) - double(mc.triangles.size())) <=
          0.005 * double(mc.triangles.size()));
  // GPU vertices coincide with CPU vertices (within 1 um) save a few near
  // differing voxels or near-zero tsdf differences; on the true surface the
  // error is the method's (projective distances at grazing angles on the
  // floor), as for the CPU mesh.
  points::KdTree tree(mc.positions);
  size_t off = 0;
  std::vector<double> err;
  std::vector<uint32_t> idx;
  std::vector<double> d2;
  for (auto& p : mg.positions) {
    tree.knn(p, 1, idx, d2);
    off += d2[0] > 1e-12;
    err.push_back(sc.distance(p));
  }
  std::sort(err.begin(), err.end());
  double mean = 0;
  for (double e : err) mean += e / double(err.size());
  INFO("vertices off the CPU mesh " << off << " of " << mg.size() << "; surface error mean " << mean
                                    << ", p99 " << err[err.size() * 99 / 100] << ", max " << err.back());
  REQUIRE(off <= mg.size() / 200);
  REQUIRE(mean < 0.15 * o.voxel);
  REQUIRE(err[err.size() * 99 / 100] < 0.6 * o.voxel);
  REQUIRE(err.back() < 1.5 * o.voxel);
  CHECK(ctx.validation_errors() == 0);
}

TEST_CASE("GPU TSDF reruns are bit-identical while the voxel planes grow", "[points][tsdf][gpu]") {
  auto& ctx = gpu::default_context();
  Scene sc;
  const int W = 64, H = 48;
  points::Intrinsics K{50, 50, 31.7, 23.4};
  auto views = render(sc, K, W, H);
  points::TsdfOptions o;
  o.voxel = 0.006;
  o.max_depth = 2.5;
  points::TsdfVolumeGpu first(ctx, o);
  first.integrate(views[0].depth, nullptr, K, views[0].T);
  auto run = [&] {
    points::TsdfVolumeGpu v(ctx, o);
    for (auto& f : views) v.integrate(f.depth, nullptr, K, f.T);
    return v.download();
  };
  points::TsdfVolume a = run(), b = run();
  // The planes are sized at 1.5x the first frame's blocks: later frames grow them.
  REQUIRE(a.block_count() > 2 * first.block_count());
  REQUIRE(a.block_keys() == b.block_keys());
  size_t same = 0, total = 0;
  for (auto& k : a.block_keys())
    for (int i = 0; i < 512; ++i) {
      Eigen::Vector3i g = 8 * k + Eigen::Vector3i(i % 8, (i / 8) % 8, i / 64);
      float t0, w0, t1, w1;
      Eigen::Vector3f c0, c1;
      a.voxel(g, t0, w0, c0), b.voxel(g, t1, w1, c1);
      same += std::memcmp(&t0, &t1, 4) == 0 && w0 == w1;
      ++total;
    }
  REQUIRE(same == total);
  CHECK(ctx.validation_errors() == 0);
}

TEST_CASE("GPU TSDF refuses blocks beyond its key range", "[points][tsdf][gpu]") {
  auto& ctx = gpu::default_context();
  points::TsdfOptions o;
  o.voxel = 0.001;  // z range +-511 blocks = +-4 m
  ImageF depth(4, 4, 1);
  for (int y = 0; y < 4; ++y)
    for (int x = 0; x < 4; ++x) depth.at(x, y) = 6.f;
  points::TsdfVolumeGpu v(ctx, o);
  REQUIRE_THROWS_WITH(v.integrate(depth, nullptr, {4, 4, 1.5, 1.5}, Eigen::Matrix4d::Identity()),
                      Catch::Contains("key range"));
}
