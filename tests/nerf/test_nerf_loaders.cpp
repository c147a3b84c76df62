// The NeRF loader on a dataset written by the test: transforms.json and COLMAP
// text give the same grid-space cameras (distortion kept) and pixels.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>

#include "camera_scene.h"
#include "core/error.h"
#include "nerf/dataset.h"
#include "test_util.h"

using namespace px;
using namespace px::nerf;

TEST_CASE("nerf: a COLMAP model loads the same cameras as transforms.json", "[nerf][io]") {
  auto dir = test::scratch("nerf-colmap");
  io::Distortion dist;
  dist.k1 = -0.12, dist.k2 = 0.03, dist.p1 = 0.002, dist.p2 = -0.001;
  test::write_camera_scene(dir, dist);
  Dataset t = load_dataset(dir.string(), "train", true, 2);
  std::filesystem::remove(dir / "transforms_train.json");
  Dataset c = load_dataset(dir.string(), "", true, 2);
  REQUIRE(t.cameras.size() == 10);
  REQUIRE(c.cameras.size() == 10);
  CHECK(c.scale == t.scale);
  CHECK(c.aabb_scale == t.aabb_scale);
  for (size_t i = 0; i < 10; ++i) {
    const NerfCamera &a = t.cameras[i], &b = c.cameras[i];
    INFO("camera " << i);
    for (int k = 0; k < 12; ++k) CHECK(std::abs(a.c2w[k] - b.c2w[k]) <= 1e-6);
    for (auto [x, y] : {std::pair{a.fx, b.fx}, {a.fy, b.fy}, {a.cx, b.cx}, {a.cy, b.cy}, {a.k1, b.k1},
                        {a.k2, b.k2}, {a.p1, b.p1}, {a.p2, b.p2}})
      CHECK(std::abs(x - y) <= 1e-6);
    CHECK(a.width == 32);
    CHECK(b.width == 32);
    CHECK(a.image_offset == b.image_offset);
    CHECK(std::filesystem::path(t.files[i]).filename() == std::filesystem::path(c.files[i]).filename());
  }
  CHECK(t.cameras[0].k1 == Approx(-0.12));
  CHECK(t.pixels == c.pixels);
  // Splits as splat's: every 8th image by name is val/test.
  CHECK(load_dataset(dir.string(), "train", false).cameras.size() == 8);
  CHECK(load_dataset(dir.string(), "val", false).cameras.size() == 2);
  std::filesystem::remove_all(dir);
}
