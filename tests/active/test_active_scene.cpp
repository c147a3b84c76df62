// Structured light through the scene renderer's projector: shading and
// shadows against an analytic check, and decoded depth against the exact depth.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>

#include "active/decode_gpu.h"
#include "core/log.h"
#include "scene/renderer.h"
#include "scene/scene.h"
#include "test_util.h"

using namespace px;
using namespace px::active;

namespace {

// A 0.4 m box and a 0.2 m sphere on a plane; the projector 0.3 m to the
// camera's right (camera x), aimed at the same point.
scene::Scene make_scene(const char* material) {
  const std::string text = strf(R"({
    "camera": {"width": 160, "height": 120, "fov": 60}, "supersample": 1, "ambient": 0.1, "lights": [],
    "background": {"color": 0.5},
    "materials": {"m": {"type": "%s", "color": [0.8, 0.7, 0.6], "color2": [0.3, 0.3, 0.3], "scale": 3}},
    "objects": [{"shape": "plane", "size": [4, 4], "material": "m"},
                {"shape": "box", "size": [0.4, 0.4, 0.4], "position": [0, 0, 0.2], "material": "m"},
                {"shape": "sphere", "radius": 0.2, "position": [0.5, 0.2, 0.2], "material": "m"}],
    "projector": {"position": [0.3, -2, 1.5], "target": [0, 0, 0.2], "camera": {"width": 320, "height": 240, "fov": 55},
                  "intensity": 0.8}})",
                                material);
  return scene::parse_scene(text, "test.json", ".");
}

const Eigen::Matrix4d kCam = scene::look_at({0, -2, 1.5}, {0, 0, 0.2});

// World point of a rendered pixel (centre at x + 0.5).
Eigen::Vector3d world(const io::Intrinsics& k, int x, int y, double z) {
  const Eigen::Vector4d p((x + 0.5 - k.cx) / k.fx * z, (y + 0.5 - k.cy) / k.fy * z, z, 1);
  return (kCam * p).head<3>();
}

// Does the segment from p towards `to` pass through the axis-aligned box [lo, hi]?
bool hits_box(const Eigen::Vector3d& p, const Eigen::Vector3d& to, const Eigen::Vector3d& lo,
              const Eigen::Vector3d& hi) {
  double t0 = 1e-6, t1 = 1;
  const Eigen::Vector3d d = to - p;
  for (int a = 0; a < 3; ++a) {
    double u = (lo[a] - p[a]) / d[a], v = (hi[a] - p[a]) / d[a];
    if (u > v) std::swap(u, v);
    t0 = std::max(t0, u), t1 = std::min(t1, v);
  }
  return t0 < t1;
}

double segment_distance(const Eigen::Vector3d& p, const Eigen::Vector3d& to, const Eigen::Vector3d& c) {
  const Eigen::Vector3d d = to - p;
  const double t = std::clamp((c - p).dot(d) / d.squaredNorm(), 0.0, 1.0);
  return (p + t * d - c).norm();
}

}  // namespace

TEST_CASE("scene projector: Lambert shading and shadows", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  scene::Scene sc = make_scene("constant");
  const scene::Projector pr = *sc.projector;
  scene::Renderer r(ctx, sc);
  const auto lit = r.render(sc.intrinsics, {kCam}, 1)[0];
  r.set_projector(std::nullopt);
  const auto dark = r.render(sc.intrinsics, {kCam}, 1)[0];
  const io::Intrinsics& k = sc.intrinsics;
  const Eigen::Vector3d cp = pr.c2w.block<3, 1>(0, 3);
  const Eigen::Matrix4d w2p = pr.c2w.inverse();
  int plane = 0, shadowed = 0, wrong = 0;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      if (lit.instance.at(x, y) != 1) continue;  // the plane only: its normal is +z
      const Eigen::Vector3d p = world(k, x, y, lit.depth.at(x, y));
      const Eigen::Vector3d q = (w2p * p.homogeneous()).head<3>();
      const double u = pr.intrinsics.fx * q.x() / q.z() + pr.intrinsics.cx;
      const double v = pr.intrinsics.fy * q.y() / q.z() + pr.intrinsics.cy;
      if (u < 1 || v < 1 || u > pr.intrinsics.width - 1 || v > pr.intrinsics.height - 1) continue;
      // The sphere is tessellated (24 segments): skip rays through the band
      // between its inscribed and its true radius.
      const double ds = segment_distance(p, cp, {0.5, 0.2, 0.2});
      if (ds > 0.2 * 0.985 && ds < 0.2) continue;
      ++plane;
      const bool shadow = ds < 0.2 || hits_box(p, cp, {-0.2, -0.2, 0}, {0.2, 0.2, 0.4});
      shadowed += shadow;
      const double cosine = (cp - p).normalized().z();
      for (int c = 0; c < 3; ++c) {
        const double albedo = sc.materials[1].color[c];
        const double want = albedo * (0.1 + (shadow ? 0 : 0.8 * cosine));
        CHECK(dark.color.at(x, y, c) == Approx(albedo * 0.1).margin(1e-5));
        wrong += std::abs(lit.color.at(x, y, c) - want) > 1e-4;
      }
    }
  INFO("plane pixels " << plane << ", shadowed " << shadowed << ", wrong channels " << wrong);
  CHECK(shadowed > 100);
  // Only pixels whose projector ray grazes the box's silhouette may differ.
  CHECK(wrong <= 3 * plane / 1000);
}

TEST_CASE("scene projector: bad pattern and projector fields", "[gpu]") {
  scene::Scene sc = make_scene("constant");
  scene::Renderer r(gpu::default_context(), sc);
  scene::Projector p = *sc.projector;
  p.pattern = ImageF(3, 3, 1);
  CHECK_THROWS_AS(r.set_projector(p), Error);
  CHECK_THROWS_WITH(
      scene::parse_scene(R"({"objects": [{"shape": "box"}], "projector": {"position": [0, 0, 1]}})", "p.json",
                         "."),
      Catch::Contains("p.json: projector.target: missing"));
  CHECK_THROWS_WITH(scene::parse_scene(R"({"objects": [{"shape": "box"}], "projector": {"position": [0, 0, 1],
                                          "target": [0, 0, 0], "pattern": "none.png"}})",
                                       "p.json", "."),
                    Catch::Contains("p.json: projector.pattern: image"));
}

// The setup's error budget, noise-free: the decoded phase is exact except for
// the renderer's bilinear pattern sampling, which turns a fringe sampled at
// pixel centres into a cosine shifted by arg((1 - f) + f e^{i w}) - f w at
// fraction f between centres (w = 2 pi / period), plus float rounding. Depth
// error <= |dZ/dcolumn| * that column error.
TEST_CASE("sl through the scene renderer: depth within the predicted bound, no 2pi errors", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  scene::Scene sc = make_scene("noise");  // textured: the decode divides albedo out
  scene::Projector pr = *sc.projector;
  const io::Intrinsics& k = sc.intrinsics;
  PatternOptions po;
  po.width = pr.intrinsics.width, po.height = pr.intrinsics.height, po.period = 16;
  const auto patterns = make_patterns(po);
  scene::Renderer r(ctx, sc);
  std::vector<ImageF> caps;
  ImageF truth;
  for (const ImageF& pat : patterns) {
    pr.pattern = pat;
    r.set_projector(pr);
    auto v = r.render(k, {kCam}, 1)[0];
    ImageF c(k.width, k.height, 1);
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x)
        c.at(x, y) = (v.color.at(x, y, 0) + v.color.at(x, y, 1) + v.color.at(x, y, 2)) / 3;
    caps.push_back(std::move(c));
    truth = v.depth;
  }
  ProjectorCamera rig;  // OpenCV pixel centres: the renderer's minus 0.5
  rig.camera.width = k.width, rig.camera.height = k.height;
  rig.camera.k = {k.fx, k.fy, k.cx - 0.5, k.cy - 0.5};
  rig.projector = {pr.intrinsics.fx, pr.intrinsics.fy, pr.intrinsics.cx - 0.5, pr.intrinsics.cy - 0.5};
  const Eigen::Matrix4d m = pr.c2w.inverse() * kCam;
  rig.R = m.topLeftCorner<3, 3>(), rig.T = m.topRightCorner<3, 1>();
  const SlResult res = decode_gpu(ctx, caps, {po.steps, po.period, po.gray_bits(), 0.01f}, {&rig});

  const double om = 2 * M_PI / po.period;
  double interp = 0;
  for (int i = 0; i <= 1000; ++i) {
    const double f = i / 1000.0;
    interp = std::max(interp, std::abs(std::atan2(f * std::sin(om), 1 - f + f * std::cos(om)) - f * om) / om);
  }
  const double col_bound = interp + 1e-3;  // + float rounding of a phase of up to 2 pi * 20
  int inside = 0, valid = 0, jumps = 0, over = 0;
  double worst = 0;
  for (int y = 0; y < k.height; ++y)
    for (int x = 0; x < k.width; ++x) {
      const double z = truth.at(x, y);
      if (z <= 0) continue;
      const geometry::Vec2 n = rig.camera.unproject(geometry::Vec2(x, y));
      const geometry::Vec3 q = rig.R * geometry::Vec3(n.x() * z, n.y() * z, z) + rig.T;
      const double u = rig.projector.fx * q.x() / q.z() + rig.projector.cx;
      const double v = rig.projector.fy * q.y() / q.z() + rig.projector.cy;
      // Away from the pattern's border, where the bilinear sampling clamps.
      if (u < 1 || v < 1 || u > po.width - 2 || v > po.height - 2) continue;
      ++inside;
      const double zd = res.depth.at(x, y);
      if (!std::isfinite(zd)) continue;  // shadowed or grazing
      ++valid;
      jumps += std::abs(phase_to_column(res.phase.unwrapped.at(x, y), po.period) - u) > po.period / 2;
      // |dZ/dcolumn| from the triangulation itself.
      ImageF ph(1, 1, 1);
      auto depth_at = [&](double col) {
        ProjectorCamera one = rig;
        one.camera.width = one.camera.height = 1;
        one.camera.k.cx -= x, one.camera.k.cy -= y;
        ph.at(0, 0) = float(2 * M_PI * col / po.period);
        return double(depth_from_phase(ph, po.period, one).at(0, 0));
      };
      const double slope = std::abs(depth_at(u + 0.05) - depth_at(u - 0.05)) / 0.1;
      const double e = std::abs(zd - z);
      worst = std::max(worst, e);
      over += e > slope * col_bound + 2e-6 * z;
    }
  INFO("inside " << inside << ", valid " << valid << ", worst " << worst << " m, column bound " << col_bound);
  CHECK(jumps == 0);
  CHECK(over == 0);
  CHECK(valid > inside * 0.8);  // the rest: shadows of the box and sphere
  // GPU triangulation against the CPU reference on the GPU's own phase.
  const ImageF cpu = depth_from_phase(res.phase.unwrapped, po.period, rig);
  px::test::expect_near(res.depth, cpu, 0, 1e-5);
}
