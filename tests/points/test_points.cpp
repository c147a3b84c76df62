#include <catch2/catch.hpp>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include "core/error.h"
#include "points/features.h"
#include "points/filters.h"
#include "points/kdtree.h"
#include "points/normals.h"
#include "points/registration.h"

using namespace px;
using io::PointCloud;

namespace {
std::vector<Eigen::Vector3d> random_points(size_t n, uint32_t seed, double scale = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-scale, scale);
  std::vector<Eigen::Vector3d> p(n);
  for (auto& x : p) x = {u(rng), u(rng), u(rng)};
  return p;
}
// A small "room": floor, two walls and a box, sampled irregularly -- enough
// structure to constrain all six degrees of freedom.
PointCloud room(uint32_t seed, size_t n = 4000) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  PointCloud pc;
  for (size_t i = 0; i < n; ++i) {
    double a = u(rng) * 4, b = u(rng) * 3;
    switch (i % 5) {
      case 0:
        pc.positions.push_back({a, b, 0});
        break;
      case 1:
        pc.positions.push_back({a, 0, b * 0.8});
        break;
      case 2:
        pc.positions.push_back({0, b, a * 0.6});
        break;
      case 3:
        pc.positions.push_back({1.5 + 0.5 * u(rng), 1.0 + 0.7 * u(rng), 0.9});
        break;
      default:
        pc.positions.push_back({1.5 + 0.5 * u(rng), 1.0, 0.9 * u(rng)});
        break;
    }
  }
  pc.width = uint32_t(pc.size());
  return pc;
}
Eigen::Matrix4d pose(double deg, const Eigen::Vector3d& axis, const Eigen::Vector3d& t) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 3>(0, 0) = Eigen::AngleAxisd(deg * M_PI / 180, axis.normalized()).toRotationMatrix();
  T.block<3, 1>(0, 3) = t;
  return T;
}
PointCloud transformed(const PointCloud& pc, const Eigen::Matrix4d& T) {
  PointCloud o = pc;
  for (auto& p : o.positions) p = T.block<3, 3>(0, 0) * p + T.block<3, 1>(0, 3);
  for (auto& n : o.normals) n = (T.block<3, 3>(0, 0).cast<float>() * n);
  return o;
}
}  // namespace

TEST_CASE("kd-tree kNN, radius and hybrid match brute force", "[points][search]") {
  auto pts = random_points(1023, 7);
  points::KdTree tree(pts);
  auto q = random_points(20, 8);
  std::vector<uint32_t> idx;
  std::vector<double> d2;
  for (auto& x : q) {
    std::vector<std::pair<double, uint32_t>> all;
    for (uint32_t i = 0; i < pts.size(); ++i) all.push_back({(pts[i] - x).squaredNorm(), i});
    std::sort(all.begin(), all.end());
    REQUIRE(tree.knn(x, 7, idx, d2) == 7);
    for (int k = 0; k < 7; ++k) REQUIRE(idx[size_t(k)] == all[size_t(k)].second);
    size_t inside =
        size_t(std::count_if(all.begin(), all.end(), [](auto& e) { return e.first < 0.3 * 0.3; }));
    REQUIRE(size_t(tree.radius(x, 0.3, idx, d2)) == inside);
    REQUIRE(std::is_sorted(d2.begin(), d2.end()));
    REQUIRE(size_t(tree.hybrid(x, 0.3, 5, idx, d2)) == std::min<size_t>(5, inside));
    uint32_t j;
    double dd;
    REQUIRE(tree.nearest(x, j, dd));
    REQUIRE(j == all[0].second);
    REQUIRE(tree.nearest(x, j, dd, std::sqrt(all[0].first) * 0.99) == false);
  }
}

TEST_CASE("Voxel downsample follows Open3D's grid and averages every attribute", "[points][filter]") {
  PointCloud pc;
  // min bound 0 -> origin -0.5: voxel 0 spans [-0.5, 0.5), voxel 1 [0.5, 1.5).
  pc.positions = {{0, 0, 0}, {0.4, 0, 0}, {0.6, 0, 0}, {1.4, 0, 0}, {0, 0, 0.7}};
  pc.colors = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 1}, {1, 1, 1}};
  pc.normals = {{0, 0, 1}, {0, 0, 1}, {1, 0, 0}, {0, 1, 0}, {0, 0, -1}};
  pc.intensity = {1, 3, 5, 7, 9};
  pc.add_field("t").values = {10, 20, 30, 40, 50};
  PointCloud v = points::voxel_downsample(pc, 1.0);
  REQUIRE(v.size() == 3);
  // Ascending (z, y, x) voxel order.
  REQUIRE(v.positions[0].isApprox(Eigen::Vector3d(0.2, 0, 0)));
  REQUIRE(v.positions[1].isApprox(Eigen::Vector3d(1.0, 0, 0)));
  REQUIRE(v.positions[2].isApprox(Eigen::Vector3d(0, 0, 0.7)));
  REQUIRE(v.colors[0].isApprox(Eigen::Vector3f(0.5f, 0.5f, 0)));
  REQUIRE(v.normals[1].isApprox(Eigen::Vector3f(1, 1, 0).normalized()));
  REQUIRE(v.intensity[1] == 6.f);
  REQUIRE(v.field("t")->values[0] == 15);
  REQUIRE_THROWS_AS(points::voxel_downsample(pc, 0), Error);
}

TEST_CASE("Crops, pass-through and sampling keep the right points", "[points][filter]") {
  PointCloud pc;
  for (int i = 0; i < 100; ++i) pc.positions.push_back({double(i), 0, 0});
  pc.add_field("f").values.resize(100);
  for (int i = 0; i < 100; ++i) pc.fields[0].values[size_t(i)] = i % 10;
  std::vector<size_t> kept;
  REQUIRE(points::crop_aabb(pc, {10, -1, -1}, {19, 1, 1}, &kept).size() == 10);
  REQUIRE(kept.front() == 10);
  points::Obb box;
  box.center = {50, 0, 0};
  box.R =
      Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();  // box x-axis along world y
  box.half = {1, 4.5, 1};
  REQUIRE(points::crop_obb(pc, box).size() == 9);
  REQUIRE(points::pass_through(pc, "f", 0, 0).size() == 10);
  REQUIRE(points::pass_through(pc, "x", 0, 49.5, true).size() == 50);
  REQUIRE_THROWS_AS(points::pass_through(pc, "nope", 0, 1), Error);
  REQUIRE(points::uniform_downsample(pc, 3).size() == 34);
  auto r1 = points::random_downsample(pc, 0.25, 5), r2 = points::random_downsample(pc, 0.25, 5);
  REQUIRE(r1.size() == 25);
  REQUIRE(r1.positions == r2.positions);
  // FPS on a line: 0, then the far end, then the middle.
  points::farthest_point_sample(pc, 3, &kept);
  REQUIRE(kept == std::vector<size_t>{0, 99, 49});
}

TEST_CASE("Statistical outlier removal has Open3D's semantics", "[points][filter]") {
  PointCloud pc;
  for (int i = 0; i < 10; ++i) pc.positions.push_back({double(i), 0, 0});
  pc.positions.push_back({100, 0, 0});
  std::vector<size_t> kept;
  points::statistical_outlier_removal(pc, 2, 1.0, &kept);
  // k=2 includes the point itself: means are 0.5 for the line, 45.5 for the outlier.
  REQUIRE(kept.size() == 10);
  REQUIRE(std::find(kept.begin(), kept.end(), 10) == kept.end());
  // Hand computation of the threshold: mean of means and Bessel std.
  std::vector<double> m(10, 0.5);
  m.push_back(45.5);
  double mu = 0;
  for (double x : m) mu += x;
  mu /= 11;
  double sq = 0;
  for (double x : m) sq += (x - mu) * (x - mu);
  double thr = mu + 1.0 * std::sqrt(sq / 10);
  REQUIRE(thr < 45.5);  // the outlier lies beyond mean + 1 std
  PointCloud r = points::radius_outlier_removal(pc, 1.5, 3);
  REQUIRE(r.size() == 8);  // the two line ends have only 2 points in their ball
}

TEST_CASE("PCA normals on a plane, curvature, and orientation", "[points][normals]") {
  PointCloud pc;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int i = 0; i < 500; ++i) pc.positions.push_back({u(rng), u(rng), 0.3});
  points::estimate_normals(pc, points::Neighbourhood::Knn(12));
  for (auto& n : pc.normals) REQUIRE(std::abs(std::abs(n.z()) - 1) < 1e-5);
  for (double c : pc.field("curvature")->values) REQUIRE(c < 1e-9);
  points::orient_towards_viewpoint(pc, {0, 0, -5});
  for (auto& n : pc.normals) REQUIRE(n.z() < 0);
  points::orient_along_direction(pc, {0, 0, 1});
  for (auto& n : pc.normals) REQUIRE(n.z() > 0);

  // Sphere: MST propagation must make all normals agree (all outward).
  PointCloud s;
  for (int i = 0; i < 2000; ++i) s.positions.push_back(Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized());
  points::estimate_normals(s, points::Neighbourhood::Hybrid(0.3, 15));
  points::orient_consistent(s, 10);
  size_t outward = 0;
  for (size_t i = 0; i < s.size(); ++i) outward += s.normals[i].cast<double>().dot(s.positions[i]) > 0;
  REQUIRE(outward == s.size());
}

TEST_CASE("ICP variants recover a known pose; fitness and RMSE as Open3D", "[points][registration]") {
  PointCloud tgt = room(1);
  Eigen::Matrix4d T = pose(4, {0.2, 0.3, 1}, {0.15, -0.1, 0.05});
  // source = T^-1 target, so registering source onto target must give T.
  PointCloud src = transformed(room(2), T.inverse());
  points::estimate_normals(tgt, points::Neighbourhood::Knn(15));
  points::IcpOptions o;
  o.max_dist = 0.5;
  o.max_iterations = 60;
  for (int m = 0; m < 3; ++m) {
    auto r = m == 0   ? points::icp_point_to_point(src, tgt, Eigen::Matrix4d::Identity(), o)
             : m == 1 ? points::icp_point_to_plane(src, tgt, Eigen::Matrix4d::Identity(), o)
                      : points::gicp(src, tgt, Eigen::Matrix4d::Identity(), o);
    auto [rot, tr] = points::pose_error(r.T, T);
    INFO("method " << m << " rot " << rot << " tr " << tr);
    REQUIRE(rot < (m == 0 ? 0.3 : 0.1));
    REQUIRE(tr < (m == 0 ? 0.03 : 0.01));
    REQUIRE(r.fitness > 0.99);
  }
  // Definitions: 2 of 4 source points within max_dist; RMSE over those two.
  PointCloud a, b;
  a.positions = {{0, 0, 0}, {10, 0, 0}, {20, 0, 0}, {30, 0, 0}};
  b.positions = {{0, 0.1, 0}, {10, 0.2, 0}};
  points::KdTree tb(b.positions);
  auto e = points::evaluate_registration(a.positions, tb, Eigen::Matrix4d::Identity(), 1.0);
  REQUIRE(e.fitness == 0.5);
  REQUIRE(e.inlier_rmse == Approx(std::sqrt((0.01 + 0.04) / 2)));
  REQUIRE_THROWS_AS(points::icp_point_to_plane(src, room(3), Eigen::Matrix4d::Identity(), o), Error);
}

TEST_CASE("Robust kernels tolerate gross outliers", "[points][registration]") {
  PointCloud tgt = room(4);
  Eigen::Matrix4d T = pose(3, {1, 0, 0.2}, {0.1, 0.05, -0.05});
  PointCloud src = transformed(room(5), T.inverse());
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.4, 0.4);
  for (size_t i = 0; i < src.size(); i += 4) src.positions[i] += Eigen::Vector3d(u(rng), u(rng), u(rng));
  points::estimate_normals(tgt, points::Neighbourhood::Knn(15));
  points::IcpOptions o;
  o.max_dist = 0.5;
  o.max_iterations = 60;
  auto plain = points::icp_point_to_plane(src, tgt, Eigen::Matrix4d::Identity(), o);
  double err_plain = points::pose_error(plain.T, T).second;
  for (const char* k : {"huber:0.05", "cauchy:0.05", "tukey:0.1"}) {
    o.kernel = points::RobustKernel::parse(k);
    auto r = points::icp_point_to_plane(src, tgt, Eigen::Matrix4d::Identity(), o);
    double err = points::pose_error(r.T, T).second;
    INFO(k << " " << err << " vs plain " << err_plain);
    REQUIRE(err < 0.01);
    REQUIRE(err <= err_plain);
  }
  REQUIRE_THROWS_AS(points::RobustKernel::parse("welsch"), Error);
}

TEST_CASE("NDT converges on the room", "[points][registration]") {
  PointCloud tgt = room(6, 20000);
  Eigen::Matrix4d T = pose(3, {0, 0, 1}, {0.1, 0.1, 0.0});
  PointCloud src = transformed(room(7, 6000), T.inverse());
  points::NdtOptions o;
  o.resolution = 0.5;
  auto r = points::ndt(src, tgt, Eigen::Matrix4d::Identity(), o);
  auto [rot, tr] = points::pose_error(r.T, T);
  INFO(rot << " deg " << tr << " m");
  REQUIRE(rot < 0.5);
  REQUIRE(tr < 0.03);
}

TEST_CASE("FPFH is rigid-invariant with Open3D's block sums; RANSAC finds a large pose",
          "[points][features]") {
  PointCloud tgt = points::voxel_downsample(room(8, 30000), 0.08);
  points::estimate_normals(tgt, points::Neighbourhood::Hybrid(0.3, 30));
  points::orient_towards_viewpoint(tgt, {2, 1.5, 2});
  Eigen::Matrix4d T = pose(50, {0.3, 0.2, 1}, {1.5, -2, 0.5});
  PointCloud src = transformed(tgt, T.inverse());
  auto nb = points::Neighbourhood::Hybrid(0.4, 100);
  auto ft = points::compute_fpfh(tgt, nb), fs = points::compute_fpfh(src, nb);
  double worst = 0;
  for (size_t i = 0; i < ft.size(); ++i)
    for (int j = 0; j < 33; ++j)
      worst = std::max(worst, double(std::abs(ft[i][size_t(j)] - fs[i][size_t(j)])));
  REQUIRE(worst < 0.05);
  // SPFH blocks sum to 100 and the weighted neighbour sum adds 100 more.
  for (int b = 0; b < 3; ++b) {
    double s = 0;
    for (int j = 0; j < 11; ++j) s += ft[10][size_t(11 * b + j)];
    REQUIRE(s == Approx(200).epsilon(1e-4));
  }
  points::RansacOptions ro;
  ro.max_dist = 0.12;
  ro.distance_check = 0.12;
  auto r = points::ransac_registration(src, tgt, fs, ft, ro);
  auto [rot, tr] = points::pose_error(r.T, T);
  INFO(rot << " deg " << tr << " m");
  REQUIRE(rot < 2);
  REQUIRE(tr < 0.1);
  auto r2 = points::ransac_registration(src, tgt, fs, ft, ro);
  REQUIRE(r2.T == r.T);  // per-iteration seeds: reproducible
}

TEST_CASE("ISS keypoints are separated by the non-max radius", "[points][features]") {
  PointCloud pc = points::voxel_downsample(room(9, 30000), 0.05);
  auto k = points::iss_keypoints(pc, 0.25, 0.3);
  REQUIRE(!k.empty());
  REQUIRE(k.size() < pc.size() / 10);
  for (size_t a = 0; a < k.size(); ++a)
    for (size_t b = a + 1; b < k.size(); ++b)
      REQUIRE((pc.positions[k[a]] - pc.positions[k[b]]).norm() >= 0.3);
}

TEST_CASE("transformed moves points and turns normals; merge keeps what every input has", "[points]") {
  io::PointCloud a;
  a.positions = {{1, 0, 0}, {0, 2, 0}};
  a.normals = {{1, 0, 0}, {0, 1, 0}};
  a.colors = {{1, 0, 0}, {0, 1, 0}};
  a.add_field("gps_time").values = {5, 6};
  a.width = 2;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.topLeftCorner<3, 3>() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix() * 2.0;
  T.topRightCorner<3, 1>() = Eigen::Vector3d(10, 0, 0);
  io::PointCloud b = points::transformed(a, T);
  CHECK((b.positions[0] - Eigen::Vector3d(10, 2, 0)).norm() < 1e-12);
  CHECK((b.positions[1] - Eigen::Vector3d(6, 0, 0)).norm() < 1e-12);
  CHECK((b.normals[0] - Eigen::Vector3f(0, 1, 0)).norm() < 1e-6);  // unit again despite the scale
  CHECK(b.field("gps_time")->values[1] == 6);
  Eigen::Matrix4d P = T;
  P(3, 0) = 1;
  CHECK_THROWS_WITH(points::transformed(a, P, "t.txt"),
                    Catch::Contains("t.txt") && Catch::Contains("affine"));
  io::PointCloud c;
  c.positions = {{0, 0, 1}};
  c.colors = {{0, 0, 1}};
  c.add_field("intensity_raw").values = {3};
  c.width = 1;
  c.triangles = {{0, 0, 0}};
  a.triangles = {{0, 1, 1}};
  std::vector<std::string> dropped;
  io::PointCloud m = points::merge({a, c}, &dropped);
  REQUIRE(m.size() == 3);
  CHECK(m.has_colors());
  CHECK(!m.has_normals());
  CHECK(m.fields.empty());
  CHECK(m.triangles.size() == 2);
  CHECK(m.triangles[1] == std::array<uint32_t, 3>{2, 2, 2});
  CHECK(dropped == std::vector<std::string>{"field gps_time", "field intensity_raw", "normals"});
}
