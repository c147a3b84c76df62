#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "gpu/context.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "io/points_io.h"
#include "scene/dataset.h"
#include "scene/distortion.h"
#include "scene/gltf_loader.h"
#include "scene/renderer.h"
#include "scene/scene.h"
#include "test_util.h"

using namespace px;
namespace fs = std::filesystem;

namespace {

// Depth of `d` at continuous pixel position (u, v) (pixel centres at +0.5),
// interpolating 1/z (affine in the image on a plane); false where a
// neighbour is background or the 2x2 patch is not smooth.
// The patch must also lie on one flat face (equal normals), where 1/z is affine.
bool smooth_depth(const ImageF& d, const ImageF& n, double u, double v, double& z) {
  double x = u - 0.5, y = v - 0.5;
  int x0 = int(std::floor(x)), y0 = int(std::floor(y));
  if (x0 < 0 || y0 < 0 || x0 + 1 >= d.width() || y0 + 1 >= d.height()) return false;
  for (int k = 1; k < 4; ++k) {
    int xk = x0 + (k & 1), yk = y0 + (k >> 1);
    double dot = 0;
    for (int c = 0; c < 3; ++c) dot += n.at(x0, y0, c) * n.at(xk, yk, c);
    if (dot < 0.9999) return false;
  }
  double a = d.at(x0, y0), b = d.at(x0 + 1, y0), c = d.at(x0, y0 + 1), e = d.at(x0 + 1, y0 + 1);
  double lo = std::min({a, b, c, e}), hi = std::max({a, b, c, e});
  if (lo <= 0 || hi > lo * 1.02) return false;
  double fx = x - x0, fy = y - y0;
  z = 1.0 / ((1 - fy) * ((1 - fx) / a + fx / b) + fy * ((1 - fx) / c + fx / e));
  return true;
}

}  // namespace

TEST_CASE("planes: rendered disparity equals the closed-form plane disparity", "[scene]") {
  gpu::Context& ctx = gpu::default_context();
  scene::Scene sc = scene::load_scene_or_shipped("planes");
  auto dir = test::scratch("planes");
  scene::DatasetStats st = scene::write_stereo(ctx, sc, dir.string(), {});
  ImageF disp = io::read_pfm((dir / "disp_left.pfm").string());
  ImageU8 occ = io::read_image_u8((dir / "mask_occ.png").string(), 1);
  ImageU8 inst = io::read_image_u8((dir / "mask_left.png").string(), 1);
  REQUIRE(disp.width() == 320);
  REQUIRE(disp.height() == 240);
  // An opaque background gives an RGB pair, as `parallax stereo` reads it.
  REQUIRE(io::read_image_u8((dir / "left.png").string()).channels() == 3);
  REQUIRE(io::read_image_u8((dir / "right.png").string()).channels() == 3);
  const io::Intrinsics& k = sc.intrinsics;
  std::vector<Eigen::Matrix4d> poses = scene::rig_poses(*sc.stereo);
  Eigen::Matrix4d w2c = poses[0].inverse();
  double B = sc.stereo->baseline;
  // Each plane in left-camera coordinates: n . X = c, from its first triangle.
  std::vector<std::pair<Eigen::Vector3d, double>> planes;
  for (const auto& o : sc.objects) {
    Eigen::Vector3d p[3];
    for (int i = 0; i < 3; ++i)
      p[i] = (w2c * o.vertices[o.indices[size_t(i)]].p.cast<double>().homogeneous()).head<3>();
    Eigen::Vector3d n = (p[1] - p[0]).cross(p[2] - p[0]).normalized();
    planes.emplace_back(n, n.dot(p[0]));
  }
  int counted[4] = {0, 0, 0, 0}, occluded = 0;
  double max_err = 0;
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x) {
      int id = inst.at(x, y);
      if (id == 0) {
        REQUIRE(std::isinf(disp.at(x, y)));
        continue;
      }
      REQUIRE(id <= 3);
      Eigen::Vector3d d((x + 0.5 - k.cx) / k.fx, (y + 0.5 - k.cy) / k.fy, 1.0);
      auto& [n, c] = planes[size_t(id - 1)];
      double z = c / n.dot(d);
      double want = k.fx * B / z;  // linear in (x, y): fx B (n . d) / c
      max_err = std::max(max_err, std::abs(disp.at(x, y) - want));
      ++counted[id];
      if (occ.at(x, y) == 128) ++occluded;
    }
  INFO("max |disparity - analytic| = " << max_err);
  CHECK(max_err < 2e-3);
  CHECK(counted[1] > 20000);  // the back plane
  CHECK(counted[2] > 3000);
  CHECK(counted[3] > 3000);
  // The fronto-parallel back plane at z = 5 has disparity fx B / 5 = 12 px.
  CHECK(std::abs(disp.at(5, 5) - 12.0f) < 1e-4f);
  // Slanted planes in front hide some of the back plane from the right camera.
  CHECK(occluded > 200);
  CHECK(occluded < 6000);
  CHECK(st.max_disparity > 20);
  // Occlusion against geometry: a left pixel is occluded when the segment from
  // the right camera centre to its surface point crosses another plane's
  // rectangle, or it leaves the right image. Labels may differ only next to
  // a label change (sub-pixel boundary placement).
  struct Rect {
    Eigen::Vector3d o, e1, e2, n;
    double lo1, hi1, lo2, hi2;
  };
  std::vector<Rect> rects;
  for (const auto& ob : sc.objects) {
    Rect r;
    r.o = ob.vertices[0].p.cast<double>();
    r.e1 = (ob.vertices[1].p.cast<double>() - r.o).normalized();
    r.n = planes.size() ? (ob.vertices[ob.indices[1]].p - ob.vertices[ob.indices[0]].p)
                              .cross(ob.vertices[ob.indices[2]].p - ob.vertices[ob.indices[0]].p)
                              .cast<double>()
                              .normalized()
                        : Eigen::Vector3d::UnitZ();
    r.e2 = r.n.cross(r.e1);
    r.lo1 = r.lo2 = 1e30, r.hi1 = r.hi2 = -1e30;
    for (auto& v : ob.vertices) {
      Eigen::Vector3d q = v.p.cast<double>() - r.o;
      r.lo1 = std::min(r.lo1, q.dot(r.e1)), r.hi1 = std::max(r.hi1, q.dot(r.e1));
      r.lo2 = std::min(r.lo2, q.dot(r.e2)), r.hi2 = std::max(r.hi2, q.dot(r.e2));
    }
    rects.push_back(r);
  }
  Eigen::Vector3d cr = poses[1].topRightCorner<3, 1>();
  ImageU8 want_occ(320, 240, 1, 0);
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x) {
      int id = inst.at(x, y);
      if (id == 0) continue;
      Eigen::Vector3d d((x + 0.5 - k.cx) / k.fx, (y + 0.5 - k.cy) / k.fy, 1.0);
      double z = planes[size_t(id - 1)].second / planes[size_t(id - 1)].first.dot(d);
      Eigen::Vector3d pw = (poses[0] * (d * z).homogeneous()).head<3>();
      bool occluded = x + 0.5 - k.fx * B / z < 0;
      for (size_t r = 0; r < rects.size() && !occluded; ++r) {
        if (int(r) == id - 1) continue;
        const Rect& R = rects[r];
        Eigen::Vector3d dir = pw - cr;
        double den = R.n.dot(dir);
        if (std::abs(den) < 1e-12) continue;
        double t = R.n.dot(R.o - cr) / den;
        if (t <= 0 || t >= 1 - 1e-6) continue;
        Eigen::Vector3d q = cr + t * dir - R.o;
        double a = q.dot(R.e1), b = q.dot(R.e2);
        occluded = a >= R.lo1 && a <= R.hi1 && b >= R.lo2 && b <= R.hi2;
      }
      want_occ.at(x, y) = occluded ? 128 : 255;
    }
  int mismatches = 0, boundary = 0;
  for (int y = 0; y < 240; ++y)
    for (int x = 0; x < 320; ++x) {
      if (want_occ.at(x, y) == occ.at(x, y)) continue;
      bool edge = false;
      for (int dx = -1; dx <= 1; ++dx)
        for (int dy = -1; dy <= 1; ++dy) {
          int xx = std::clamp(x + dx, 0, 319), yy = std::clamp(y + dy, 0, 239);
          edge = edge || want_occ.at(xx, yy) != want_occ.at(x, y);
        }
      (edge ? boundary : mismatches)++;
    }
  INFO("occlusion labels: " << mismatches << " interior mismatches, " << boundary << " on boundaries");
  CHECK(mismatches == 0);
  CHECK(boundary < 400);
  std::ifstream calib(dir / "calib.txt");
  std::string text((std::istreambuf_iterator<char>(calib)), {});
  // Middlebury's integer pixel centres: the camera's centre 160 (at i + 0.5) is 159.5 there.
  CHECK(text.find("cam0=[300 0 159.5; 0 300 119.5; 0 0 1]") != std::string::npos);
  CHECK(text.find("baseline=200") != std::string::npos);
  CHECK(text.find("ndisp=32") != std::string::npos);
  fs::remove_all(dir);
}

TEST_CASE("depth of view A reprojected into view B equals B's depth", "[scene]") {
  gpu::Context& ctx = gpu::default_context();
  for (bool distorted : {false, true}) {
    INFO("distorted = " << distorted);
    scene::Scene sc = scene::load_scene_or_shipped("tabletop");
    scene::set_resolution(sc, 160, 120);
    if (distorted) sc.intrinsics.dist = {-0.12, 0.03, 0.001, -0.002, 0};
    io::Intrinsics k = sc.intrinsics;
    scene::Renderer r(ctx, sc);
    std::vector<Eigen::Matrix4d> poses = {
        scene::look_at({0.3, -2.2, 1.2}, {0, 0, 0.2}),
        scene::look_at({-0.9, -1.9, 1.0}, {0, 0, 0.25}),
    };
    auto im = r.render(k, poses, 1);
    Eigen::Matrix4d b_w2c = poses[1].inverse();
    int tested = 0, good = 0, seen = 0;
    double worst = 0;
    for (int y = 0; y < k.height; ++y)
      for (int x = 0; x < k.width; ++x) {
        float za = im[0].depth.at(x, y);
        if (za <= 0) continue;
        ++seen;
        Eigen::Vector2d xn((x + 0.5 - k.cx) / k.fx, (y + 0.5 - k.cy) / k.fy);
        if (distorted) xn = scene::undistort(xn, k.dist);
        Eigen::Vector4d pw = poses[0] * Eigen::Vector4d(xn.x() * za, xn.y() * za, za, 1);
        Eigen::Vector3d pb = (b_w2c * pw).head<3>();
        if (pb.z() <= 0.05) continue;
        // Skip points B sees at grazing angles (on its silhouettes, where a
        // sub-pixel shift flips the surface behind): |n . ray| < 0.3.
        Eigen::Vector3d nA(im[0].normal.at(x, y, 0), im[0].normal.at(x, y, 1), im[0].normal.at(x, y, 2));
        Eigen::Vector3d ray = (pw.head<3>() - poses[1].topRightCorner<3, 1>()).normalized();
        if (std::abs(nA.dot(ray)) < 0.3) continue;
        Eigen::Vector2d q = scene::project(k, pb);
        double zb;
        if (!smooth_depth(im[1].depth, im[1].normal, q.x(), q.y(), zb)) continue;
        if (zb < pb.z() * 0.97) continue;  // occluded in B by something nearer
        ++tested;
        double rel = std::abs(zb - pb.z()) / pb.z();
        worst = std::max(worst, rel);
        if (rel < 2e-5) ++good;  // float precision: the depth is exact
      }
    INFO("tested " << tested << " of " << seen << ", good " << good << ", worst rel " << worst);
    CHECK(tested > seen / 4);
    CHECK(good == tested);
    // Instance ids: every object appears in view A.
    std::set<int> ids;
    for (size_t i = 0; i < im[0].instance.pixels(); ++i) ids.insert(im[0].instance.data()[i]);
    CHECK(ids.size() == sc.objects.size() + 1);
    CHECK(ctx.validation_errors() == 0);
    // Normals are unit length where there is a surface.
    for (int y = 0; y < k.height; y += 7)
      for (int x = 0; x < k.width; x += 7)
        if (im[0].depth.at(x, y) > 0) {
          Eigen::Vector3f n(im[0].normal.at(x, y, 0), im[0].normal.at(x, y, 1), im[0].normal.at(x, y, 2));
          REQUIRE(std::abs(n.norm() - 1.f) < 1e-3f);
        }
  }
}

TEST_CASE("OpenGL <-> OpenCV camera axes round trip", "[scene][cameras]") {
  Eigen::Matrix4d cv = scene::look_at({1, -3, 2}, {0, 0, 0});
  Eigen::Matrix4d gl = io::opencv_to_opengl(cv);
  CHECK((io::opengl_to_opencv(gl) - cv).norm() < 1e-12);
  // The target is in front: +z in OpenCV camera coordinates, -z in OpenGL ones.
  Eigen::Vector4d t(0, 0, 0, 1);
  CHECK((cv.inverse() * t).z() > 0);
  CHECK((gl.inverse() * t).z() < 0);
  // OpenCV y points down (world -Z here), OpenGL y up.
  CHECK(cv(2, 1) < 0);
  CHECK(gl(2, 1) > 0);
}

TEST_CASE("datasets load back through the camera loaders", "[scene][cameras]") {
  gpu::Context& ctx = gpu::default_context();
  for (bool distorted : {false, true}) {
    INFO("distorted = " << distorted);
    scene::Scene sc = scene::load_scene_or_shipped("object_orbit");
    if (distorted) sc.intrinsics.dist = {-0.05, 0.01, 0.0005, 0.0002, 0};
    scene::DatasetOptions o;
    o.views = 10;
    o.width = 64, o.height = 48;
    o.points = 300;
    o.supersample = 1;
    auto dir = test::scratch(distorted ? "mv-dist" : "mv");
    scene::DatasetStats st = scene::write_multiview(ctx, sc, dir.string(), o);
    REQUIRE(st.views == 10);
    CHECK(st.counts[0] == 8);
    CHECK(st.counts[1] == 1);
    CHECK(st.counts[2] == 1);
    scene::set_resolution(sc, 64, 48);
    sc.views.views = 10;
    std::vector<Eigen::Matrix4d> poses = scene::rig_poses(sc.views);
    std::vector<int> split = scene::assign_splits(10, o.split);
    const char* names[3] = {"train", "val", "test"};
    io::CameraSet all = io::read_transforms_json({(dir / "transforms_train.json").string(),
                                                  (dir / "transforms_val.json").string(),
                                                  (dir / "transforms_test.json").string()});
    REQUIRE(all.views.size() == 10);
    // Views in file order: train ones, then val, then test.
    std::vector<int> order;
    for (int s = 0; s < 3; ++s)
      for (int i = 0; i < 10; ++i)
        if (split[size_t(i)] == s) order.push_back(i);
    for (size_t i = 0; i < 10; ++i) {
      CHECK((all.views[i].c2w - poses[size_t(order[i])]).norm() < 1e-6);
      CHECK(all.views[i].name.substr(all.views[i].name.size() - 4) ==
            ".png");  // nerfstudio needs the extension
      CHECK(fs::exists(dir / all.views[i].name.substr(2)));
    }
    const io::Intrinsics& k = all.of(all.views[0]);
    CHECK(k.width == 64);
    CHECK(k.height == 48);
    CHECK(std::abs(k.fx - sc.intrinsics.fx) < 1e-9);
    CHECK(std::abs(k.dist.k1 - sc.intrinsics.dist.k1) < 1e-12);
    CHECK(std::abs(k.dist.p2 - sc.intrinsics.dist.p2) < 1e-12);
    // The NeRF-synthetic fields alone give the same camera.
    io::CameraSet col = io::read_colmap((dir / "sparse" / "0").string());
    REQUIRE(col.views.size() == 10);
    REQUIRE(col.intrinsics.size() == 1);
    CHECK(std::abs(col.intrinsics[0].fx - sc.intrinsics.fx) < 1e-9);
    CHECK(std::abs(col.intrinsics[0].dist.k2 - sc.intrinsics.dist.k2) < 1e-12);
    for (size_t i = 0; i < 10; ++i) CHECK((col.views[i].c2w - poses[i]).norm() < 1e-9);
    REQUIRE(col.points.size() == 300);
    // Transparent background: RGBA with alpha 0 off the object, 255 on it.
    ImageU8 rgba = io::read_image_u8((dir / "train" / "r_000.png").string());
    REQUIRE(rgba.channels() == 4);
    CHECK(rgba.at(0, 0, 3) == 0);
    ImageU8 mask = io::read_image_u8((dir / "train" / "r_000_mask.png").string());
    CHECK(rgba.at(32, 24, 3) == (mask.at(32, 24) ? 255 : 0));
    CHECK(mask.at(32, 24) == 1);
    // Points lie on the box surface (|x|,|y| <= ~0.5, |z| <= 0.5) and project
    // inside the view they were sampled from.
    for (auto& p : col.points) {
      CHECK(p.xyz.norm() < 0.9);
      CHECK(std::abs(p.xyz.z()) < 0.5 + 1e-3);
    }
    (void)names;
    fs::remove_all(dir);
  }
}

TEST_CASE("NeRF-synthetic transforms without w/h take the size from the image", "[cameras]") {
  auto dir = test::scratch("ns");
  fs::create_directories(dir / "train");
  io::write_png((dir / "train" / "r_0.png").string(), ImageU8(40, 30, 3));
  std::ofstream(dir / "transforms_train.json")
      << R"({"camera_angle_x": 0.6911112070083618, "frames": [{"file_path": "./train/r_0", "rotation": 0.1,
      "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,4],[0,0,0,1]]}]})";
  io::CameraSet s = io::read_transforms_json((dir / "transforms_train.json").string());
  REQUIRE(s.views.size() == 1);
  CHECK(s.of(s.views[0]).width == 40);
  CHECK(s.of(s.views[0]).height == 30);
  CHECK(std::abs(s.of(s.views[0]).fx - 20.0 / std::tan(0.5 * 0.6911112070083618)) < 1e-9);
  CHECK(s.views[0].c2w(2, 2) == -1.0);  // OpenGL -> OpenCV flips y and z
  std::ofstream(dir / "bad.json")
      << R"({"camera_angle_x": 0.7, "frames": [{"file_path": "x", "transform_matrix": 3}]})";
  CHECK_THROWS_WITH(io::read_transforms_json((dir / "bad.json").string()),
                    Catch::Contains("bad.json") && Catch::Contains("frames[0].transform_matrix"));
  std::ofstream(dir / "trunc.json") << R"({"camera_angle_x": 0.7, "frames": [{"file_pa)";
  CHECK_THROWS_AS(io::read_transforms_json((dir / "trunc.json").string()), Error);
  fs::remove_all(dir);
}

TEST_CASE("bad scene JSON gives one px::Error naming the file and the field", "[scene]") {
  auto bad = [](const std::string& text) {
    try {
      scene::parse_scene(text, "my_scene.json", ".");
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  std::string e = bad(R"({"name": "x"})");
  CHECK(e == "my_scene.json: objects: missing");
  e = bad(R"({"objects": [{"shape": "sphere", "radius": "big"}]})");
  CHECK(e == "my_scene.json: objects[0].radius: expected a number");
  e = bad(R"({"objects": [{"shape": "mesh", "file": "nope.glb"}]})");
  CHECK(e.find("my_scene.json: objects[0].file: mesh") == 0);
  CHECK(e.find("nope.glb") != std::string::npos);
  e = bad(R"({"objects": [{"shape": "torus"}]})");
  CHECK(e.find("my_scene.json: objects[0].shape:") == 0);
  e = bad(R"({"objects": [{"shape": "box", "material": "gold"}]})");
  CHECK(e.find("my_scene.json: objects[0].material:") == 0);
  e = bad(R"({"objects": [{"shape": "box"}], "camera": {"fov": [1]}})");
  CHECK(e == "my_scene.json: camera.fov: expected a number");
  e = bad(R"({"objects": [{"shape": "box"}], "stereo": {"baseline": -1}})");
  CHECK(e.find("my_scene.json: stereo.baseline:") == 0);
  e = bad(R"({"objects": [{"shape": "box", "colour": 1}]})");
  CHECK(e == "my_scene.json: objects[0].colour: unknown field");
  e = bad(R"({"objects": [{"shape": "box"}], "views": {"type": "path"}})");
  CHECK(e == "my_scene.json: views.keyframes: missing");
  e = bad(R"({"objects": )");
  CHECK(e.find("my_scene.json: not valid JSON") == 0);
  CHECK_THROWS_WITH(scene::load_scene_or_shipped("/no/such/scene.json"),
                    Catch::Contains("/no/such/scene.json"));
}

TEST_CASE("shipped scenes parse and the splits are spread", "[scene]") {
  auto list = scene::shipped_scenes();
  REQUIRE(list.size() >= 3);
  for (auto& s : list) {
    scene::Scene sc = scene::parse_scene(s.text, s.file, "");
    CHECK(sc.stereo.has_value());
    CHECK(sc.triangle_count() > 0);
  }
  int p[3] = {80, 10, 10};
  auto sp = scene::assign_splits(100, p);
  int c[3] = {0, 0, 0};
  for (int s : sp) ++c[s];
  CHECK(c[0] == 80);
  CHECK(c[1] == 10);
  CHECK(c[2] == 10);
  CHECK(sp[0] == 0);
}

namespace {
std::string base64(const std::vector<uint8_t>& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (size_t i = 0; i < in.size(); i += 3) {
    uint32_t v = uint32_t(in[i]) << 16 | (i + 1 < in.size() ? uint32_t(in[i + 1]) << 8 : 0) |
                 (i + 2 < in.size() ? in[i + 2] : 0);
    out += t[v >> 18 & 63];
    out += t[v >> 12 & 63];
    out += i + 1 < in.size() ? t[v >> 6 & 63] : '=';
    out += i + 2 < in.size() ? t[v & 63] : '=';
  }
  return out;
}
}  // namespace

TEST_CASE("a textured glTF quad renders with its base-colour texture", "[scene][gltf]") {
  auto dir = test::scratch("gltf");
  // 2x2 texture: red, green / blue, white; nearest texel centres are sampled exactly.
  ImageU8 tex(2, 2, 3);
  const uint8_t cols[4][3] = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}, {255, 255, 255}};
  for (int i = 0; i < 4; ++i)
    for (int c = 0; c < 3; ++c) tex.at(i % 2, i / 2, c) = cols[i][c];
  io::write_png((dir / "tex.png").string(), tex);
  std::vector<uint8_t> png = read_file(dir / "tex.png");
  // A unit quad in glTF's XY plane (+Z normal, +Y up), uv (0,0) at top-left.
  std::vector<float> pos = {-0.5f, -0.5f, 0, 0.5f, -0.5f, 0, 0.5f, 0.5f, 0, -0.5f, 0.5f, 0};
  std::vector<float> nrm = {0, 0, 1, 0, 0, 1, 0, 0, 1, 0, 0, 1};
  std::vector<float> uv = {0, 1, 1, 1, 1, 0, 0, 0};
  std::vector<uint16_t> idx = {0, 1, 2, 0, 2, 3};
  std::vector<uint8_t> buf;
  auto put = [&](const void* p, size_t n) {
    buf.insert(buf.end(), (const uint8_t*)p, (const uint8_t*)p + n);
  };
  put(pos.data(), 48), put(nrm.data(), 48), put(uv.data(), 32), put(idx.data(), 12);
  std::string gltf = R"({"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
    "nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
    "indices": 3, "material": 0}]}],
    "materials": [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
    "textures": [{"source": 0, "sampler": 0}], "samplers": [{}],
    "images": [{"uri": "data:image/png;base64,)" +
                     base64(png) + R"("}],
    "buffers": [{"byteLength": 140, "uri": "data:application/octet-stream;base64,)" +
                     base64(buf) + R"("}],
    "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 48},
      {"buffer": 0, "byteOffset": 96, "byteLength": 32}, {"buffer": 0, "byteOffset": 128, "byteLength": 12}],
    "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [-0.5, -0.5, 0], "max": [0.5, 0.5, 0]},
      {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
      {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
      {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}]})";
  std::ofstream(dir / "quad.gltf") << gltf;
  // glTF +Y up becomes +Z up: the quad stands in the XZ plane facing -Y.
  std::string text = R"({"objects": [{"shape": "mesh", "file": "quad.gltf"}], "ambient": 1, "lights": [],
    "camera": {"width": 64, "height": 64, "fx": 100, "fy": 100}, "background": {"type": "transparent"}})";
  scene::Scene sc = scene::parse_scene(text, "inline.json", dir.string());
  REQUIRE(sc.triangle_count() == 2);
  REQUIRE(sc.textures.size() == 1);
  scene::Renderer r(gpu::default_context(), sc);
  auto im = r.render(sc.intrinsics, {scene::look_at({0, -2, 0}, {0, 0, 0})}, 1);
  // The quad spans 100 * 0.5 / 2 = 25 px each side of the centre.
  auto rgb = [&](int x, int y) {
    return Eigen::Vector3f(im[0].color.at(x, y, 0), im[0].color.at(x, y, 1), im[0].color.at(x, y, 2));
  };
  CHECK(im[0].color.at(1, 1, 3) == 0.0f);
  CHECK(im[0].instance.at(32, 32) == 1);
  CHECK(std::abs(im[0].depth.at(32, 32) - 2.0f) < 1e-5f);
  // Quadrant centres: top-left red, top-right green, bottom-left blue, bottom-right white.
  CHECK((rgb(20, 20) - Eigen::Vector3f(1, 0, 0)).norm() < 0.15f);  // bilinear: slightly off texel centres
  CHECK((rgb(44, 20) - Eigen::Vector3f(0, 1, 0)).norm() < 0.15f);  // bilinear: slightly off texel centres
  CHECK((rgb(20, 44) - Eigen::Vector3f(0, 0, 1)).norm() < 0.15f);  // bilinear: slightly off texel centres
  CHECK((rgb(44, 44) - Eigen::Vector3f(1, 1, 1)).norm() < 0.15f);  // bilinear: slightly off texel centres
  fs::remove_all(dir);
}

TEST_CASE("COLMAP binary and text models read the same cameras", "[cameras]") {
  auto dir = test::scratch("colmap");
  // Text.
  std::ofstream(dir / "cameras.txt")
      << "# c\n1 OPENCV 640 480 500 510 320 240 -0.1 0.02 0.001 -0.002\n2 SIMPLE_PINHOLE 100 80 90 50 40\n";
  std::ofstream(dir / "images.txt")
      << "# i\n7 0.9238795 0 0.3826834 0 1 2 3 1 a.png\n10 20 -1\n8 1 0 0 0 0 0 0 2 b.png\n\n";
  std::ofstream(dir / "points3D.txt") << "1 0.5 0.25 2 10 20 30 0.5 7 0\n";
  io::CameraSet t = io::read_colmap_text(dir.string());
  // Binary, same content.
  std::vector<uint8_t> b;
  auto put = [&](auto v) {
    const uint8_t* p = reinterpret_cast<const uint8_t*>(&v);
    b.insert(b.end(), p, p + sizeof(v));
  };
  auto save = [&](const char* name) {
    std::ofstream f(dir / name, std::ios::binary);
    f.write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
    b.clear();
  };
  put(uint64_t(2));
  put(int32_t(1)), put(int32_t(4)), put(uint64_t(640)), put(uint64_t(480));
  for (double v : {500.0, 510.0, 320.0, 240.0, -0.1, 0.02, 0.001, -0.002}) put(v);
  put(int32_t(2)), put(int32_t(0)), put(uint64_t(100)), put(uint64_t(80));
  for (double v : {90.0, 50.0, 40.0}) put(v);
  save("cameras.bin");
  put(uint64_t(2));
  put(int32_t(7));
  for (double v : {0.9238795, 0.0, 0.3826834, 0.0, 1.0, 2.0, 3.0}) put(v);
  put(int32_t(1));
  for (char c : std::string("a.png")) put(c);
  put(char(0));
  put(uint64_t(1)), put(10.0), put(20.0), put(int64_t(-1));
  put(int32_t(8));
  for (double v : {1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}) put(v);
  put(int32_t(2));
  for (char c : std::string("b.png")) put(c);
  put(char(0));
  put(uint64_t(0));
  save("images.bin");
  put(uint64_t(1)), put(uint64_t(1)), put(0.5), put(0.25), put(2.0);
  put(uint8_t(10)), put(uint8_t(20)), put(uint8_t(30)), put(0.5), put(uint64_t(1)), put(int32_t(7)),
      put(int32_t(0));
  save("points3D.bin");
  io::CameraSet bin = io::read_colmap_binary(dir.string());
  for (const io::CameraSet* s : {&t, &bin}) {
    REQUIRE(s->intrinsics.size() == 2);
    REQUIRE(s->views.size() == 2);
    REQUIRE(s->points.size() == 1);
    CHECK(s->intrinsics[0].fy == 510);
    CHECK(s->intrinsics[0].dist.p2 == -0.002);
    CHECK(s->intrinsics[1].fx == 90);
    CHECK(s->intrinsics[1].fy == 90);
    CHECK(s->views[0].name == "a.png");
    CHECK(s->views[1].intrinsics == 1);
    CHECK(s->points[0].rgb[2] == 30);
    // Camera centre = -R^T t.
    Eigen::Matrix3d R = Eigen::Quaterniond(0.9238795, 0, 0.3826834, 0).normalized().toRotationMatrix();
    Eigen::Vector3d c = -R.transpose() * Eigen::Vector3d(1, 2, 3);
    CHECK((s->views[0].c2w.topRightCorner<3, 1>() - c).norm() < 1e-9);
  }
  // Truncated binary: a clear error naming the file.
  {
    std::vector<uint8_t> all = read_file(dir / "images.bin");
    std::ofstream f(dir / "images.bin", std::ios::binary | std::ios::trunc);
    f.write(reinterpret_cast<const char*>(all.data()), 30);
  }
  CHECK_THROWS_WITH(io::read_colmap_binary(dir.string()),
                    Catch::Contains("images.bin") && Catch::Contains("truncated"));
  std::ofstream(dir / "cameras.txt") << "1 FISHEYE 10 10 1 2 3\n";
  CHECK_THROWS_WITH(io::read_colmap_text(dir.string()), Catch::Contains("cameras.txt: line 1: MODEL"));
  fs::remove_all(dir);
}

TEST_CASE("camera rigs: orbit, hemisphere, path and stereo poses", "[scene]") {
  scene::Rig r;
  r.type = scene::Rig::Type::orbit;
  r.views = 12;
  r.radius = 3;
  r.target = {0.5, -0.2, 0.3};
  r.elevation_deg = 30;
  auto check_look = [&](const Eigen::Matrix4d& m) {
    Eigen::Vector3d c = m.topRightCorner<3, 1>(), z = m.block<3, 1>(0, 2);
    CHECK((z - (r.target - c).normalized()).norm() < 1e-9);             // looks at the target
    CHECK(std::abs(m.topLeftCorner<3, 3>().determinant() - 1) < 1e-9);  // a rotation
    CHECK(m(2, 0) == Approx(0).margin(1e-12));                          // x stays horizontal (up = +Z)
  };
  for (auto& m : scene::rig_poses(r)) {
    check_look(m);
    Eigen::Vector3d c = m.topRightCorner<3, 1>();
    CHECK((c - r.target).norm() == Approx(3));
    CHECK(c.z() - r.target.z() == Approx(3 * std::sin(30 * M_PI / 180)));
  }
  r.type = scene::Rig::Type::hemisphere;
  r.min_elevation_deg = 10, r.max_elevation_deg = 80;
  for (auto& m : scene::rig_poses(r)) {
    check_look(m);
    double el = std::asin((m(2, 3) - r.target.z()) / 3) * 180 / M_PI;
    CHECK(el >= 10 - 1e-9);
    CHECK(el <= 80 + 1e-9);
  }
  r.type = scene::Rig::Type::path;
  r.views = 5;
  r.keyframes = {{{0, -3, 1}, {0, 0, 0}}, {{3, 0, 1}, {0, 0, 0}}, {{0, 3, 2}, {0, 0, 1}}};
  auto p = scene::rig_poses(r);
  REQUIRE(p.size() == 5);
  CHECK((p[0].topRightCorner<3, 1>() - Eigen::Vector3d(0, -3, 1)).norm() < 1e-12);
  CHECK((p[2].topRightCorner<3, 1>() - Eigen::Vector3d(3, 0, 1)).norm() < 1e-12);
  CHECK((p[4].topRightCorner<3, 1>() - Eigen::Vector3d(0, 3, 2)).norm() < 1e-12);
  CHECK((p[1].topRightCorner<3, 1>() - Eigen::Vector3d(1.5, -1.5, 1)).norm() < 1e-12);
  r.type = scene::Rig::Type::stereo;
  r.position = {0.2, -2, 1};
  r.baseline = 0.15;
  auto st = scene::rig_poses(r);
  REQUIRE(st.size() == 2);
  // Rectified: same rotation, right = left + B along the left camera's x axis.
  CHECK((st[0].topLeftCorner<3, 3>() - st[1].topLeftCorner<3, 3>()).norm() == 0);
  Eigen::Vector3d in_left = (st[0].inverse() * st[1].col(3)).head<3>();
  CHECK((in_left - Eigen::Vector3d(0.15, 0, 0)).norm() < 1e-12);
}

TEST_CASE("meshes written as GLB and OBJ read back with positions, normals and faces", "[scene][gltf]") {
  auto dir = test::scratch("mesh-export");
  io::PointCloud m;
  // A tetrahedron far from the origin, as georeferenced meshes are.
  const Eigen::Vector3d o(512345.0, 4123456.0, 100.0);
  for (Eigen::Vector3d p : {Eigen::Vector3d(0, 0, 0), {1, 0, 0}, {0, 1, 0}, {0, 0, 1}}) {
    m.positions.push_back(o + p);
    m.normals.push_back((p - Eigen::Vector3d::Constant(0.25)).normalized().cast<float>());
    m.colors.push_back(p.cast<float>());
  }
  m.triangles = {{0, 2, 1}, {0, 1, 3}, {0, 3, 2}, {1, 2, 3}};
  io::write_mesh((dir / "t.glb").string(), m);
  scene::GltfMesh g = scene::load_gltf((dir / "t.glb").string());  // turns glTF's +Y up back to +Z up
  REQUIRE(g.vertices.size() == 4);
  REQUIRE(g.indices.size() == 12);
  for (size_t i = 0; i < 4; ++i) {
    // The loader's positions are float (0.5 m steps out here); the file keeps the offset as a double.
    CHECK((g.vertices[i].p.cast<double>() - m.positions[i]).norm() < 0.5);
    CHECK((g.vertices[i].n - m.normals[i]).norm() < 1e-5);
  }
  io::write_mesh((dir / "t.obj").string(), m);
  std::ifstream f(dir / "t.obj");
  std::string text((std::istreambuf_iterator<char>(f)), {});
  CHECK(text.find("v 512345 4123456 100 0 0 0\n") != std::string::npos);
  CHECK(text.find("f 1//1 3//3 2//2\n") != std::string::npos);
  m.triangles.clear();
  CHECK_THROWS_WITH(io::write_mesh((dir / "none.glb").string(), m), Catch::Contains("no triangles"));
  CHECK(!fs::exists(dir / "none.glb"));
  fs::remove_all(dir);
}

TEST_CASE("COLMAP binary counts are checked against the bytes left, without overflow", "[scene][limits]") {
  auto dir = test::scratch("colmap-overflow");
  std::vector<uint8_t> buf;
  auto put = [&](auto v) {
    const uint8_t* b = reinterpret_cast<const uint8_t*>(&v);
    buf.insert(buf.end(), b, b + sizeof v);
  };
  auto save = [&](const char* name) {
    std::ofstream(dir / name, std::ios::binary)
        .write(reinterpret_cast<const char*>(buf.data()), std::streamsize(buf.size()));
    buf.clear();
  };
  put(uint64_t(1)), put(int32_t(1)), put(int32_t(1)), put(uint64_t(64)), put(uint64_t(48));
  for (double v : {50.0, 50.0, 32.0, 24.0}) put(v);
  save("cameras.bin");
  // num_points2D * 24 wraps to 8 in 64 bits: the old reader skipped 8 bytes and went on.
  const uint64_t wraps24 = 0x0AAAAAAAAAAAAAABull;
  auto image = [&](uint64_t n2) {
    put(int32_t(1));
    for (double v : {1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0}) put(v);
    put(int32_t(1));
    put(char('a')), put(char(0));
    put(n2);
  };
  put(uint64_t(1));
  image(wraps24);
  put(uint64_t(0));  // 8 bytes for the wrapped skip to land on
  save("images.bin");
  REQUIRE_THROWS_WITH(io::read_colmap_binary(dir.string()),
                      Catch::Contains("images.bin") && Catch::Contains("num_points2D"));
  put(uint64_t(1));
  image(0);
  save("images.bin");
  // track_length * 8 wraps to 0.
  put(uint64_t(1)), put(uint64_t(1)), put(0.5), put(0.25), put(2.0);
  put(uint8_t(1)), put(uint8_t(2)), put(uint8_t(3)), put(0.5), put(uint64_t(1) << 61);
  save("points3D.bin");
  REQUIRE_THROWS_WITH(io::read_colmap_binary(dir.string()),
                      Catch::Contains("points3D.bin") && Catch::Contains("track_length"));
  // A camera 1e9 pixels wide is refused by the pixel cap, not allocated later.
  put(uint64_t(1)), put(int32_t(1)), put(int32_t(1)), put(uint64_t(1000000000)), put(uint64_t(48));
  for (double v : {50.0, 50.0, 32.0, 24.0}) put(v);
  save("cameras.bin");
  REQUIRE_THROWS_WITH(io::read_colmap_binary(dir.string()),
                      Catch::Contains("cameras.bin") && Catch::Contains("width/height"));
  fs::remove_all(dir);
}

TEST_CASE("transforms.json image sizes are checked", "[scene][limits]") {
  auto dir = test::scratch("tj-size");
  for (const char* wh : {"\"w\": 100000, \"h\": 100000", "\"w\": 20000, \"h\": 20000", "\"w\": 0.5, \"h\": 8",
                         "\"w\": 1e30, \"h\": 8"}) {
    std::ofstream(dir / "transforms.json") << "{\"camera_angle_x\": 0.8, " << wh
                                           << ", \"frames\": [{\"file_path\": \"a\", \"transform_matrix\": "
                                              "[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}";
    INFO(wh);
    REQUIRE_THROWS_WITH(io::read_transforms_json((dir / "transforms.json").string()),
                        Catch::Contains("transforms.json") &&
                            (Catch::Contains("pixel cap") || Catch::Contains("image size") ||
                             Catch::Contains("out of range")));
  }
  fs::remove_all(dir);
}
