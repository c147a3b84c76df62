// The NeRF loader on a dataset written by the test: transforms.json and COLMAP
// text give the same cameras (distortion kept) and pixels; COLMAP worlds are
// normalised into the grid.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <random>

#include <Eigen/Geometry>

#include "camera_scene.h"
#include "core/error.h"
#include "nerf/dataset.h"
#include "nerf/tools.h"
#include "test_util.h"

using namespace px;
using namespace px::nerf;

TEST_CASE("nerf: a COLMAP model loads the same cameras as transforms.json, normalised", "[nerf][io]") {
  auto dir = test::scratch("nerf-colmap");
  io::Distortion dist;
  dist.k1 = -0.12, dist.k2 = 0.03, dist.p1 = 0.002, dist.p2 = -0.001;
  test::write_camera_scene(dir, dist);
  Dataset t = load_dataset(dir.string(), "train", true, 2);
  std::filesystem::remove(dir / "transforms_train.json");
  Dataset c = load_dataset(dir.string(), "", true, 2);
  REQUIRE(t.cameras.size() == 10);
  REQUIRE(c.cameras.size() == 10);
  CHECK(t.world_to_grid.s == 0.33f);  // transforms.json default
  CHECK(c.world_to_grid.s != 0.33f);  // COLMAP: normalised
  CHECK(t.aabb_scale == 1);
  CHECK(c.aabb_scale == 16);
  // The same world cameras: moved into the transforms grid, they match.
  move_to(c, t.world_to_grid);
  for (size_t i = 0; i < 10; ++i) {
    const NerfCamera &a = t.cameras[i], &b = c.cameras[i];
    INFO("camera " << i);
    for (int k = 0; k < 12; ++k) CHECK(std::abs(a.c2w[k] - b.c2w[k]) <= 1e-5);
    for (auto [x, y] : {std::pair{a.fx, b.fx},
                        {a.fy, b.fy},
                        {a.cx, b.cx},
                        {a.cy, b.cy},
                        {a.k1, b.k1},
                        {a.k2, b.k2},
                        {a.p1, b.p1},
                        {a.p2, b.p2}})
      CHECK(std::abs(x - y) <= 1e-6);
    CHECK(a.width == 32);
    CHECK(b.width == 32);
    CHECK(a.image_offset == b.image_offset);
    CHECK(std::filesystem::path(t.files[i]).filename() == std::filesystem::path(c.files[i]).filename());
  }
  CHECK(t.cameras[0].k1 == Approx(-0.12));
  CHECK(t.pixels == c.pixels);
  // Splits as splat's: every 8th image by name is val/test.
  Dataset tr = load_dataset(dir.string(), "train", false), va = load_dataset(dir.string(), "val", false);
  CHECK(tr.cameras.size() == 8);
  CHECK(va.cameras.size() == 2);
  // ...normalised over every image, so the splits share one grid.
  Dataset all = load_dataset(dir.string(), "", false);
  CHECK(tr.world_to_grid.R == all.world_to_grid.R);
  CHECK(va.world_to_grid.s == all.world_to_grid.s);
  CHECK(va.world_to_grid.t == all.world_to_grid.t);
  for (int k = 0; k < 12; ++k) CHECK(va.cameras[1].c2w[k] == all.cameras[8].c2w[k]);
  std::filesystem::remove_all(dir);
}

namespace {
// OpenGL camera-to-world (3x4) at `eye` looking at `at` with `up`.
std::array<float, 12> look(const Eigen::Vector3d& eye, const Eigen::Vector3d& at, const Eigen::Vector3d& up) {
  Eigen::Vector3d z = (eye - at).normalized(), x = up.cross(z).normalized(), y = z.cross(x);
  std::array<float, 12> m;
  for (int r = 0; r < 3; ++r)
    m[4 * r] = float(x[r]), m[4 * r + 1] = float(y[r]), m[4 * r + 2] = float(z[r]),
          m[4 * r + 3] = float(eye[r]);
  return m;
}
Eigen::Vector3d grid_pos(const WorldToGrid& w, const std::array<float, 12>& m) {
  Vec3 g = w.to_grid({m[3], m[7], m[11]});
  return {g[0], g[1], g[2]};
}
}  // namespace

TEST_CASE("nerf: COLMAP normalisation centres, scales and turns the cameras upright, whatever the world",
          "[nerf][io]") {
  // Cameras on a dome looking at C, in a world turned by Q (up = Q z), scaled and moved.
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-1, 1);
  auto make = [&](const Eigen::Matrix3d& Q, double scale, const Eigen::Vector3d& C) {
    std::vector<std::array<float, 12>> cams;
    for (int i = 0; i < 14; ++i) {
      double a = 0.45 * i, h = 0.3 + 0.05 * i, r = 3.0 + 0.1 * (i % 3);
      Eigen::Vector3d local(r * std::cos(a), r * std::sin(a), r * h);
      cams.push_back(look(C + scale * (Q * local),
                          C + scale * (Q * Eigen::Vector3d(0.1 * U(rng), 0.1 * U(rng), 0)),
                          Q * Eigen::Vector3d(0, 0, 1)));
    }
    return cams;
  };
  const Eigen::Matrix3d Q1 = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Matrix3d Q2 =
      Eigen::AngleAxisd(2.1, Eigen::Vector3d(-3, 1, 0.5).normalized()).toRotationMatrix();
  rng.seed(3);
  auto a = make(Q1, 1.0, {2, -1, 5});
  rng.seed(3);
  auto b = make(Q2, 7.5, {-40, 3, 0.2});
  WorldToGrid wa = normalize_cameras(a, "a"), wb = normalize_cameras(b, "b");
  const Eigen::Vector3d mid(0.5, 0.5, 0.5);
  for (auto [w, cams] : {std::pair{wa, &a}, std::pair{wb, &b}}) {
    double mean = 0;
    for (auto& m : *cams) mean += (grid_pos(w, m) - mid).norm();
    CHECK(mean / cams->size() == Approx(0.33 * 4).epsilon(1e-4));  // colmap2nerf: mean distance 4, times 0.33
    // The mean up is +z in the grid.
    Eigen::Vector3d up = Eigen::Vector3d::Zero();
    for (auto& m : *cams) {
      float c[12];
      std::copy(m.begin(), m.end(), c);
      w.c2w_to_grid(c);
      up += Eigen::Vector3d(c[1], c[5], c[9]);
    }
    CHECK(up.normalized().z() == Approx(1).margin(1e-5));
  }
  // The same scene in two worlds: the same grid cameras up to a turn about z,
  // so heights and distances from the centre agree.
  for (size_t i = 0; i < a.size(); ++i) {
    Eigen::Vector3d pa = grid_pos(wa, a[i]) - mid, pb = grid_pos(wb, b[i]) - mid;
    INFO("camera " << i);
    CHECK(pa.z() == Approx(pb.z()).margin(1e-4));
    CHECK(pa.norm() == Approx(pb.norm()).margin(1e-4));
  }
  // The centre of attention: where the axes meet (near C) lands near the middle.
  Vec3 c = wa.to_grid({2, -1, 5});
  CHECK(Eigen::Vector3d(c[0], c[1], c[2]).isApprox(mid, 0.05));
  // Degenerate sets name the problem.
  std::vector<std::array<float, 12>> parallel = {look({0, 0, 0}, {0, 0, -1}, {0, 1, 0}),
                                                 look({1, 0, 0}, {1, 0, -1}, {0, 1, 0})};
  CHECK_THROWS_WITH(normalize_cameras(parallel, "p.bin"),
                    Catch::Contains("p.bin") && Catch::Contains("parallel"));
}

TEST_CASE("nerf: render depth (distance along the ray) becomes camera z, distortion undone", "[nerf]") {
  // A point at camera z = 2 seen through pixel (3, 2) of a distorted camera: the ray's length to it is
  // 2 |(xu, yu, 1)|; in grid units (scale s) s times that. nerf render --depth once wrote the length.
  const double xu = 0.15, yu = -0.1, k1 = -0.12, k2 = 0.03, p1 = 0.002, p2 = -0.001, s = 0.33;
  const double r2 = xu * xu + yu * yu, rad = 1 + r2 * (k1 + r2 * k2);
  const double xd = xu * rad + 2 * p1 * xu * yu + p2 * (r2 + 2 * xu * xu),
               yd = yu * rad + p1 * (r2 + 2 * yu * yu) + 2 * p2 * xu * yu;
  NerfCamera cam{};
  cam.fx = 100, cam.fy = 90;
  cam.cx = float(3.5 - cam.fx * xd), cam.cy = float(2.5 - cam.fy * yd);
  cam.k1 = float(k1), cam.k2 = float(k2), cam.p1 = float(p1), cam.p2 = float(p2);
  cam.width = 6, cam.height = 4;
  ImageF depth(6, 4, 1, 1.f);
  depth.at(3, 2) = float(s * 2 * std::sqrt(1 + r2));
  ray_depth_to_camera_z(depth, cam, float(s));
  CHECK(depth.at(3, 2) == Approx(2.0).epsilon(1e-5));
  CHECK(depth.at(0, 0) < 1 / s);  // off-axis: z is shorter than the distance
}
