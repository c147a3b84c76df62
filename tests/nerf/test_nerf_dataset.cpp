// Dataset tests: the NeRF loaders on ../shared/data/nerf (skipped when absent).
#include <catch2/catch.hpp>

#include <cmath>

#include "core/error.h"
#include "nerf/dataset.h"
#include "test_util.h"

using namespace px;
using namespace px::nerf;

TEST_CASE("lego-400 val split loads with focal from camera_angle_x and alpha", "[nerf][dataset]") {
  Dataset d = load_dataset(test::data("nerf/lego-400"), "val", true, 4);
  REQUIRE(d.cameras.size() == 100);
  REQUIRE(d.has_alpha);
  const NerfCamera& c = d.cameras[0];
  REQUIRE(c.width == 100);
  REQUIRE(c.height == 100);
  // fx = w / 2 / tan(angle_x / 2) with angle_x 0.6911.
  REQUIRE(c.fx == Approx(0.5 * 100 / std::tan(0.5 * 0.6911112070083618)).epsilon(1e-4));
  REQUIRE(d.pixels.size() == 100u * 100 * 100);
  REQUIRE(d.cameras[99].image_offset == 99u * 100 * 100);
  // Cameras sit around the unit cube after scale 0.33 and offset 0.5.
  for (auto& cam : d.cameras) {
    double r = std::hypot(cam.c2w[3] - 0.5, cam.c2w[7] - 0.5, cam.c2w[11] - 0.5);
    REQUIRE(r > 0.8);
    REQUIRE(r < 2.0);
  }
}

TEST_CASE("fox transforms.json: intrinsics, distortion and aabb_scale", "[nerf][dataset]") {
  Dataset d = load_dataset(test::data("nerf/fox"), "", false, 1);
  REQUIRE(d.cameras.size() == 50);  // 67 frames listed, 50 images present
  REQUIRE(d.aabb_scale == 4.f);
  const NerfCamera& c = d.cameras[0];
  REQUIRE(c.width == 1080);
  REQUIRE(c.height == 1920);
  REQUIRE(c.fx == Approx(1375.52f));
  REQUIRE(c.k1 == Approx(0.0578421f));
  REQUIRE(c.p2 == Approx(0.00015575f));
  REQUIRE_THROWS_AS(load_dataset(test::data("nerf"), "train", false), Error);
}
