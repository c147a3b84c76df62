#include <catch2/catch.hpp>

#include <Eigen/Geometry>

#include <cmath>
#include <map>
#include <set>

#include "points/tsdf.h"

using namespace px;

TEST_CASE("Generated marching-cubes cases use each crossed edge once and face outside", "[points][tsdf]") {
  auto pos = [](int c) { return Eigen::Vector3d(c & 1, (c >> 1) & 1, (c >> 2) & 1); };
  size_t total = 0;
  for (int cfg = 0; cfg < 256; ++cfg) {
    std::set<int> crossed, used;
    for (int e = 0; e < 12; ++e) {
      auto [a, b] = points::mc_edge(e);
      if (((cfg >> a) & 1) != ((cfg >> b) & 1)) crossed.insert(e);
    }
    const auto& tris = points::mc_triangles(cfg);
    for (auto& t : tris) {
      for (int e : t) used.insert(e);
      // Outward: stepping along the normal raises the trilinear field
      // (inside corners -1, outside +1).
      Eigen::Vector3d p[3];
      for (int k = 0; k < 3; ++k) {
        auto [a, b] = points::mc_edge(t[size_t(k)]);
        p[k] = 0.5 * (pos(a) + pos(b));
      }
      auto field = [&](const Eigen::Vector3d& q) {
        double f = 0;
        for (int c = 0; c < 8; ++c) {
          double w = 1;
          for (int a = 0; a < 3; ++a) w *= ((c >> a) & 1) ? q[a] : 1 - q[a];
          f += w * (((cfg >> c) & 1) ? -1 : 1);
        }
        return f;
      };
      Eigen::Vector3d n = (p[1] - p[0]).cross(p[2] - p[0]);
      INFO("config " << cfg << " tri " << t[0] << "," << t[1] << "," << t[2]);
      REQUIRE(n.norm() > 1e-9);
      Eigen::Vector3d m = (p[0] + p[1] + p[2]) / 3, step = 0.05 * n.normalized();
      REQUIRE(field(m + step) > field(m - step));
    }
    REQUIRE(used == crossed);
    total += tris.size();
  }
  REQUIRE(points::mc_triangles(1).size() == 1);
  REQUIRE(points::mc_triangles(3).size() == 2);
  REQUIRE(points::mc_triangles(7).size() == 3);   // pentagon
  REQUIRE(points::mc_triangles(15).size() == 2);  // axis-aligned quad
  REQUIRE(points::mc_triangles(0).empty());
  REQUIRE(total == 820);  // pins the generated table
}

TEST_CASE("TSDF fusion of a sphere gives a watertight mesh on the surface", "[points][tsdf]") {
  const Eigen::Vector3d c(0.1, -0.05, 0.0);
  const double r = 0.5;
  points::TsdfOptions o;
  o.voxel = 0.02;
  points::TsdfVolume vol(o);
  const int W = 96, H = 96;
  points::Intrinsics K{80, 80, (W - 1) / 2.0, (H - 1) / 2.0};
  // Cameras on a ring plus top and bottom, looking at the centre.
  std::vector<Eigen::Vector3d> eyes;
  for (int i = 0; i < 8; ++i)
    eyes.push_back(
        c + 1.6 * Eigen::Vector3d(std::cos(i * M_PI / 4), std::sin(i * M_PI / 4), 0.3 * ((i % 2) ? 1 : -1)));
  eyes.push_back(c + Eigen::Vector3d(0.01, 0, 1.6));
  eyes.push_back(c + Eigen::Vector3d(0.01, 0, -1.6));
  for (auto& eye : eyes) {
    Eigen::Vector3d z = (c - eye).normalized(), x = z.cross(Eigen::Vector3d::UnitZ()).normalized(),
                    y = z.cross(x);
    Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
    T.block<3, 1>(0, 0) = x, T.block<3, 1>(0, 1) = y, T.block<3, 1>(0, 2) = z, T.block<3, 1>(0, 3) = eye;
    ImageF depth(W, H, 1), col(W, H, 3);
    for (int v = 0; v < H; ++v)
      for (int u = 0; u < W; ++u) {
        Eigen::Vector3d ray =
            (x * ((u - K.cx) / K.fx) + y * ((v - K.cy) / K.fy) + z);  // z-component 1 in camera
        Eigen::Vector3d oc = eye - c;
        double a = ray.squaredNorm(), b = 2 * ray.dot(oc), cc = oc.squaredNorm() - r * r,
               disc = b * b - 4 * a * cc;
        depth.at(u, v) = disc > 0 ? float((-b - std::sqrt(disc)) / (2 * a)) : 0.f;  // z-depth: ray has unit z
        col.at(u, v, 0) = 0.8f, col.at(u, v, 1) = 0.4f, col.at(u, v, 2) = 0.2f;
      }
    vol.integrate(depth, &col, K, T);
  }
  io::PointCloud mesh = vol.extract_mesh();
  REQUIRE(mesh.triangles.size() > 2000);
  double worst = 0;
  for (auto& p : mesh.positions) worst = std::max(worst, std::abs((p - c).norm() - r));
  INFO("worst radial error " << worst);
  REQUIRE(worst < o.voxel);
  REQUIRE(mesh.has_colors());
  REQUIRE((mesh.colors[0] - Eigen::Vector3f(0.8f, 0.4f, 0.2f)).norm() < 1e-4);
  // Watertight: every edge in exactly two triangles, with opposite directions.
  std::map<std::pair<uint32_t, uint32_t>, int> edges;
  size_t outward = 0;
  for (auto& t : mesh.triangles) {
    for (int k = 0; k < 3; ++k) edges[{t[size_t(k)], t[size_t((k + 1) % 3)]}]++;
    Eigen::Vector3d n =
        (mesh.positions[t[1]] - mesh.positions[t[0]]).cross(mesh.positions[t[2]] - mesh.positions[t[0]]);
    outward += n.dot(mesh.positions[t[0]] - c) > 0;
  }
  size_t bad = 0;
  for (auto& [e, n] : edges) bad += n != 1 || !edges.count({e.second, e.first});
  REQUIRE(bad == 0);
  REQUIRE(outward == mesh.triangles.size());
}
