// The splat loaders on a dataset written by the test: transforms.json and
// COLMAP text give the same cameras and images; distorted images are undistorted.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <map>

#include "camera_scene.h"
#include "core/error.h"
#include "io/cameras.h"
#include "splat/trainer.h"
#include "test_util.h"

using namespace px;
using namespace px::splat;

namespace {
void check_same(const View& a, const View& b) {
  INFO(a.name << " vs " << b.name);
  for (int i = 0; i < 9; ++i) CHECK(std::abs(a.cam.R[i] - b.cam.R[i]) <= 1e-6);
  for (int i = 0; i < 3; ++i) CHECK(std::abs(a.cam.t[i] - b.cam.t[i]) <= 1e-6);
  CHECK(std::abs(a.cam.fx - b.cam.fx) <= 1e-6);
  CHECK(std::abs(a.cam.fy - b.cam.fy) <= 1e-6);
  CHECK(std::abs(a.cam.cx - b.cam.cx) <= 1e-6);
  CHECK(std::abs(a.cam.cy - b.cam.cy) <= 1e-6);
  CHECK(a.cam.width == b.cam.width);
  CHECK(a.cam.height == b.cam.height);
  REQUIRE(a.rgb.pixels() == b.rgb.pixels());
  for (size_t i = 0; i < a.rgb.pixels() * 3; ++i) REQUIRE(a.rgb.data()[i] == b.rgb.data()[i]);
}
}  // namespace

TEST_CASE("splat: a COLMAP model loads the same cameras as transforms.json; every 8th is test",
          "[splat][io]") {
  auto dir = test::scratch("splat-colmap");
  test::write_camera_scene(dir);
  Dataset t = load_transforms(dir.string(), 0.5f, true, false);
  Dataset c = load_colmap(dir.string(), 0.5f, true, true);
  REQUIRE(t.train.size() == 10);
  REQUIRE(c.test.size() == 2);
  REQUIRE(c.train.size() == 8);
  CHECK(c.test[0].name == "v_00.png");
  CHECK(c.test[1].name == "v_08.png");
  std::map<std::string, const View*> by_name;
  for (auto& v : t.train) by_name[v.name + ".png"] = &v;
  for (auto* split : {&c.train, &c.test})
    for (auto& v : *split) check_same(v, *by_name.at(v.name));
  CHECK(c.train[0].cam.width == 32);
  CHECK(c.points_xyz.empty());  // no points3D in this model
  // load_dataset prefers transforms_train.json, else the COLMAP model.
  CHECK(load_dataset(dir.string(), 0.5f, true, true).test.empty());
  std::filesystem::remove(dir / "transforms_train.json");
  CHECK(load_dataset(dir.string(), 0.5f, true, true).test.size() == 2);
  std::filesystem::remove_all(dir / "sparse");
  CHECK_THROWS_WITH(load_dataset(dir.string(), 1.f, false), Catch::Contains("transforms_train.json"));
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat: instant-ngp's single transforms.json holds out every 8th photo, skipping missing images",
          "[splat][io]") {
  auto dir = test::scratch("splat-single-transforms");
  test::write_camera_scene(dir);
  std::filesystem::rename(dir / "transforms_train.json", dir / "transforms.json");
  std::filesystem::remove_all(dir / "sparse");
  std::filesystem::remove(dir / "images" / "v_04.png");  // a frame without its photo, as in the fox
  Dataset d = load_dataset(dir.string(), 0.5f, false, true);
  // The 9 photos by name: the 1st and 9th (v_00, v_09) held out, the Mip-NeRF 360 protocol.
  CHECK(d.train.size() == 7);
  REQUIRE(d.test.size() == 2);
  CHECK(d.test[0].name == "v_00");
  CHECK(d.test[1].name == "v_09");
  // The same views as NeRF's loader reads (one loader for both); "" is every photo.
  io::DatasetSplit s = io::read_dataset_split(dir.string(), "train");
  CHECK(s.set.views.size() == 7);
  CHECK(s.source == (dir / "transforms.json").string());
  CHECK(io::read_dataset_split(dir.string(), "").set.views.size() == 9);
  std::filesystem::remove_all(dir);
}

TEST_CASE("splat: distorted cameras are undistorted on load to the same pinhole", "[splat][io]") {
  auto dir = test::scratch("splat-undistort");
  io::Distortion dist;
  dist.k1 = -0.3, dist.k2 = 0.05, dist.p1 = 0.004, dist.p2 = -0.003;
  test::write_camera_scene(dir, dist);
  Dataset t = load_transforms(dir.string(), 1.f, false, false);
  Dataset c = load_colmap(dir.string(), 1.f, false, false);  // OPENCV camera
  REQUIRE(c.train.size() == 10);
  for (auto* v : {&t.train[3], &c.train[3]}) {
    const Camera& k = v->cam;
    double worst = 0;
    // Inner region: every pinhole pixel there has a source pixel.
    for (int y = 8; y < k.height - 8; ++y)
      for (int x = 8; x < k.width - 8; ++x) {
        double xn = (x + 0.5 - k.cx) / k.fx, yn = (y + 0.5 - k.cy) / k.fy;
        worst = std::max({worst, std::abs(v->rgb.at(x, y, 0) - (0.5 + 0.4 * xn)),
                          std::abs(v->rgb.at(x, y, 1) - (0.5 + 0.4 * yn))});
      }
    INFO(v->name << " worst error " << worst);
    CHECK(worst < 0.01);
  }
  // The raw image is far from the pinhole one, so the check above has teeth.
  ImageF raw = io::read_image_f((dir / "images" / "v_03.png").string());
  double moved = 0;
  for (int y = 0; y < raw.height(); ++y)
    for (int x = 0; x < raw.width(); ++x)
      moved = std::max<double>(moved, std::abs(raw.at(x, y, 0) - c.train[3].rgb.at(x, y, 0)));
  CHECK(moved > 0.03);
  std::filesystem::remove_all(dir);
}
