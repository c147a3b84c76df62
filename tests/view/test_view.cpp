// The viewer without a window: camera control under synthetic events, the
// frame renderer's points (exact pixels, size, occlusion) and splats (the
// same bytes as splat::Renderer, the one `splat render` uses), layer loading
// and the camera file.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>

#include "core/error.h"
#include "gpu/context.h"
#include "io/points_io.h"
#include "splat/model.h"
#include "test_util.h"
#include "view/camera_control.h"
#include "view/scene.h"

using namespace px;
using namespace px::view;

namespace {

std::array<float, 2> project(const splat::Camera& c, const std::array<float, 3>& p) {
  float x[3];
  for (int r = 0; r < 3; ++r)
    x[r] = c.R[r * 3] * p[0] + c.R[r * 3 + 1] * p[1] + c.R[r * 3 + 2] * p[2] + c.t[r];
  return {c.fx * x[0] / x[2] + c.cx, c.fy * x[1] / x[2] + c.cy};
}

float angle(const std::array<float, 3>& a, const std::array<float, 3>& b) {
  float d = a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  float na = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]),
        nb = std::sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2]);
  return std::acos(std::clamp(d / (na * nb), -1.f, 1.f));
}

CameraControl home() {
  CameraControl c;
  c.set_up({0, 0, 1});
  c.set_fov(0.9f);
  c.look_at({3, -4, 0}, {0, 0, 0});
  return c;
}

}  // namespace

TEST_CASE("view: orbit drag turns the eye about the up axis by the stated rate", "[view]") {
  CameraControl c = home();
  const auto e0 = c.eye();
  c.button(Button::left, true);
  c.cursor(100, 100, 640);
  c.cursor(200, 100, 640);  // 100 px right
  c.button(Button::left, false);
  const auto e1 = c.eye();
  CHECK(c.take_changed());
  // Eye level with the pivot: the turn is about z only, by 100 * rate, at the same distance.
  CHECK(angle(e0, e1) == Approx(100 * kOrbitRadPerPixel).margin(1e-4));
  CHECK(e1[2] == Approx(0).margin(1e-5));
  CHECK(std::hypot(e1[0], e1[1]) == Approx(5).epsilon(1e-5));
  // Dragging up tilts: the eye leaves the horizon by 50 * rate, the distance kept.
  c.button(Button::left, true);
  c.cursor(200, 150, 640);
  const auto e2 = c.eye();
  CHECK(std::asin(std::fabs(e2[2]) / 5) == Approx(50 * kOrbitRadPerPixel).margin(1e-4));
  CHECK(std::sqrt(e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2]) == Approx(5).epsilon(1e-5));
}

TEST_CASE("view: pan moves the scene with the cursor, pixel for pixel at the pivot", "[view]") {
  CameraControl c = home();
  const auto before = c.camera(640, 480);
  const std::array<float, 3> p = c.pivot();
  auto u0 = project(before, p);
  CHECK(u0[0] == Approx(320).margin(1e-3));
  c.button(Button::right, true);
  c.cursor(10, 10, 640);
  c.cursor(47, -13, 640);  // +37, -23 px
  auto u1 = project(c.camera(640, 480), p);
  CHECK(u1[0] == Approx(320 + 37).margin(1e-2));
  CHECK(u1[1] == Approx(240 - 23).margin(1e-2));
}

TEST_CASE("view: wheel zooms by the stated factor; fly moves at the set speed; reset", "[view]") {
  CameraControl c = home();
  c.scroll(3);
  CHECK(c.distance() == Approx(5 * std::pow(kZoomPerStep, 3.f)).epsilon(1e-5));
  c.scroll(-3);
  CHECK(c.distance() == Approx(5).epsilon(1e-5));
  c.mode = Mode::fly;
  c.fly_speed = 2;
  const auto e0 = c.eye(), f = c.forward();
  c.key(Key::w, true);
  CHECK(c.update(0.25));
  c.key(Key::w, false);
  CHECK_FALSE(c.update(0.25));
  const auto e1 = c.eye();
  for (int k = 0; k < 3; ++k) CHECK(e1[k] - e0[k] == Approx(0.5f * f[k]).margin(1e-5));
  // Fly look turns about the eye, not the pivot.
  c.button(Button::left, true);
  c.cursor(0, 0, 640);
  c.cursor(30, 0, 640);
  for (int k = 0; k < 3; ++k) CHECK(c.eye()[k] == Approx(e1[k]).margin(1e-5));
  c.reset();
  for (int k = 0; k < 3; ++k) CHECK(c.eye()[k] == Approx(std::array<float, 3>{3, -4, 0}[k]).margin(1e-5));
}

TEST_CASE("view: snapping to a camera reproduces its pose", "[view]") {
  splat::Camera cam = splat::Camera::look_at({1, 2, 3}, {0, 0.5f, 0}, {0, 0, 1}, 300, 400, 300);
  CameraControl c = home();
  c.set_camera(cam);
  splat::Camera back = c.camera(400, 300);
  for (int k = 0; k < 9; ++k) CHECK(back.R[k] == Approx(cam.R[k]).margin(1e-5));
  for (int k = 0; k < 3; ++k) CHECK(back.t[k] == Approx(cam.t[k]).margin(1e-4));
  CHECK(back.fx == Approx(300).epsilon(1e-4));
}

TEST_CASE("view: the camera file round-trips (the format splat render reads)", "[view]") {
  auto dir = px::test::scratch("view-cam");
  splat::Camera cam = splat::Camera::look_at({1, 2, 3}, {0, 0.5f, 0}, {0, 0, 1}, 300, 400, 300);
  cam.cx = 190, cam.cy = 160;
  const Eigen::Vector3d origin(10, 20, 30);
  write_camera_json((dir / "c.json").string(), cam, origin);
  splat::Camera back = read_camera_json((dir / "c.json").string(), origin);
  CHECK(back.width == 400);
  CHECK(back.height == 300);
  CHECK(back.cx == Approx(190));
  for (int k = 0; k < 9; ++k) CHECK(back.R[k] == Approx(cam.R[k]).margin(1e-5));
  for (int k = 0; k < 3; ++k) CHECK(back.t[k] == Approx(cam.t[k]).margin(1e-4));
  std::filesystem::remove_all(dir);
}

TEST_CASE("view: points land on the pixels of their projection; nearer wins; size squares", "[view][gpu]") {
  gpu::Context& ctx = gpu::default_context();
  const int W = 64, H = 48;
  splat::Camera cam = splat::Camera::look_at({0, 0, -5}, {0, 0, 0}, {0, -1, 0}, 50, W, H);
  std::vector<Layer> layers(1);
  Layer& L = layers[0];
  L.kind = Layer::Kind::points;
  // Points on a grid, each aimed at a pixel centre (depth 5 + k * 0.1), and one nearer red point
  // and one farther blue point on the same pixel.
  std::vector<std::array<int, 2>> want;
  for (int k = 0; k < 12; ++k) {
    int px = 3 + 5 * k, py = 4 + 3 * k;
    float z = 5 + 0.1f * k;  // camera z
    // Invert the projection at the pixel centre (camera at z = -5 looking +z: world z = camera z - 5).
    float xc = (px + 0.5f - cam.cx) / cam.fx * z, yc = (py + 0.5f - cam.cy) / cam.fy * z;
    // look_at with up -y: camera axes equal world axes here.
    L.pos.push_back({xc, yc, z - 5});
    L.rgb.push_back({0, 1, 0});
    want.push_back({px, py});
  }
  for (int k = 0; k < 9; ++k) CHECK(cam.R[k] == (k % 4 == 0 ? 1.f : 0.f));
  auto at = [&](int px, int py, float z) {
    return Eigen::Vector3f((px + 0.5f - cam.cx) / cam.fx * z, (py + 0.5f - cam.cy) / cam.fy * z, z - 5);
  };
  L.pos.push_back(at(40, 10, 7)), L.rgb.push_back({0, 0, 1});   // far
  L.pos.push_back(at(40, 10, 6)), L.rgb.push_back({1, 0, 0});   // near: shown
  L.pos.push_back(at(40, 10, -1)), L.rgb.push_back({1, 1, 1});  // behind the camera: never
  FrameRenderer fr(ctx);
  FrameOptions fo;
  fr.sync(layers, fo);
  fr.render(cam, fo, W, H);
  ImageU8 im = fr.download_rgb(false);
  int lit = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) lit += im.at(x, y, 0) || im.at(x, y, 1) || im.at(x, y, 2);
  CHECK(lit == 13);
  for (auto [x, y] : want) {
    CHECK(int(im.at(x, y, 1)) == 255);
    CHECK(int(im.at(x, y, 0)) == 0);
  }
  CHECK(int(im.at(40, 10, 0)) == 255);
  CHECK(int(im.at(40, 10, 2)) == 0);
  // Depth mode: the ramp of the point's depth (red at far, blue at near), background elsewhere.
  fo.depth = true;
  fo.depth_near = 5, fo.depth_far = 6;
  fr.render(cam, fo, W, H);
  ImageU8 dm = fr.download_rgb(false);
  CHECK(int(dm.at(3, 4, 2)) == 255);  // z = 5: near, blue
  CHECK(int(dm.at(3, 4, 0)) == 0);
  CHECK(int(dm.at(40, 10, 0)) == 255);  // z = 6: far, red
  CHECK(int(dm.at(40, 10, 2)) == 0);
  CHECK(int(dm.at(0, 0, 0)) + dm.at(0, 0, 1) + dm.at(0, 0, 2) == 0);
  fo.depth = false;
  // Size 3: a 3 x 3 square centred on each pixel.
  L.point_size = 3;
  L.dirty = true;
  fr.sync(layers, fo);
  fr.render(cam, fo, W, H);
  im = fr.download_rgb(false);
  for (int dy = -1; dy <= 1; ++dy)
    for (int dx = -1; dx <= 1; ++dx) CHECK(int(im.at(8 + dx, 7 + dy, 1)) == 255);
  CHECK(int(im.at(10, 7, 1)) == 0);
  // Half resolution (moving): each source pixel covers 2 x 2 output pixels.
  L.point_size = 1;
  L.dirty = true;
  fr.sync(layers, fo);
  fr.render(scaled(cam, W / 2, H / 2), fo, W, H);
  im = fr.download_rgb(false);
  // The point at (8, 7) lands on source pixel (4, 3), output pixels 8-9 x 6-7.
  for (int y = 6; y <= 7; ++y)
    for (int x = 8; x <= 9; ++x) CHECK(int(im.at(x, y, 1)) == 255);
  CHECK(int(im.at(8, 8, 1)) == 0);
  CHECK(ctx.validation_errors() == 0);
}

TEST_CASE("view: splats drawn by the frame renderer are splat render's bytes", "[view][gpu]") {
  gpu::Context& ctx = gpu::default_context();
  std::vector<Layer> layers(1);
  layers[0].kind = Layer::Kind::splats;
  layers[0].model = splat::random_model(400, {-1, -1, -1, 1, 1, 1}, 1, 11);
  splat::Camera cam = splat::Camera::look_at({2.5f, -2, 1.5f}, {0, 0, 0}, {0, 0, 1}, 60, 72, 56);
  FrameRenderer fr(ctx);
  FrameOptions fo;
  fo.background = {0.2f, 0.3f, 0.4f};
  fo.bgra = true;
  fr.sync(layers, fo);
  fr.render(cam, fo, 72, 56);
  ImageU8 got = fr.download_rgb(true);
  splat::Renderer r(ctx);
  r.set_model(layers[0].model);
  splat::RenderOptions ro;
  ro.background = fo.background;
  ro.sh_degree = 1;
  ImageF ref = r.render(cam, ro).color;
  int differ = 0, nonbg = 0;
  for (int y = 0; y < 56; ++y)
    for (int x = 0; x < 72; ++x)
      for (int c = 0; c < 3; ++c) {
        int want = int(std::clamp(ref.at(x, y, c), 0.f, 1.f) * 255.f + 0.5f);
        differ += std::abs(int(got.at(x, y, c)) - want) > 0;
        nonbg += std::abs(ref.at(x, y, c) - fo.background[c]) > 0.05f;
      }
  CHECK(differ == 0);
  CHECK(nonbg > 100);  // the model is in view
}

TEST_CASE("view: layers by content; bad files name themselves", "[view]") {
  auto dir = px::test::scratch("view-layers");
  splat::write_ply((dir / "s.ply").string(), splat::random_model(10, {-1, -1, -1, 1, 1, 1}, 0, 1));
  io::PointCloud pc;
  pc.positions = {{1e6, 2e6, 3}, {1e6 + 1, 2e6, 4}};
  io::write_ply((dir / "c.ply").string(), pc);
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  bool set = false;
  Layer c = load_layer((dir / "c.ply").string(), origin, set);
  CHECK(c.kind == Layer::Kind::points);
  CHECK(origin.x() == Approx(1e6 + 0.5));  // georeferenced: recentred
  CHECK(c.pos[1].x() == Approx(0.5f));
  Layer s = load_layer((dir / "s.ply").string(), origin, set);
  CHECK(s.kind == Layer::Kind::splats);
  CHECK(s.model.size() == 10);
  // .splat: the antimatter15 layout splat::write_splat writes, back to degree 0 within its 8-bit colours.
  splat::Model m0 = splat::random_model(5, {-1, -1, -1, 1, 1, 1}, 0, 3);
  splat::write_splat((dir / "m.splat").string(), m0);
  Layer sp = load_layer((dir / "m.splat").string(), origin, set);
  REQUIRE(sp.kind == Layer::Kind::splats);
  REQUIRE(sp.model.size() == 5);
  // write_splat reorders by size x opacity: compare the sorted positions (stored as floats: exact).
  std::vector<float> xa, xb;
  for (size_t i = 0; i < 5; ++i) xa.push_back(m0.means[i * 3]), xb.push_back(sp.model.means[i * 3]);
  std::sort(xa.begin(), xa.end());
  std::sort(xb.begin(), xb.end());
  CHECK(xa == xb);
  {
    std::ofstream f(dir / "short.splat", std::ios::binary);
    f << std::string(40, '\0');
  }
  {
    std::ofstream f(dir / "bad.ply");
    f << "ply\nformat binary_little_endian 1.0\nelement vertex 1000\nproperty float x\n";
  }
  auto msg = [&](const std::string& p) {
    try {
      load_layer(p, origin, set);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  CHECK_THAT(msg((dir / "bad.ply").string()), Catch::Contains("bad.ply") && Catch::Contains("end_header"));
  CHECK_THAT(msg((dir / "none.ply").string()), Catch::Contains("none.ply"));
  CHECK_THAT(msg((dir / "short.splat").string()),
             Catch::Contains("short.splat") && Catch::Contains("32-byte"));
  CHECK_THAT(msg((dir / "x.txt").string()), Catch::Contains("x.txt"));
  std::filesystem::remove_all(dir);
}
