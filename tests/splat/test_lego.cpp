// Needs ../shared/data/nerf/lego-400 (label `dataset`); kept tiny: 50x50 images.
#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "gpu/context.h"
#include "io/image_io.h"
#include "splat/trainer.h"
#include "test_util.h"

using namespace px;
using namespace px::splat;

TEST_CASE("splat loads lego-400 transforms and a short training run improves val PSNR", "[splat][dataset]") {
  Dataset d = load_transforms(px::test::data("nerf/lego-400"), 0.125f, true);
  REQUIRE(d.train.size() == 100);
  REQUIRE(d.test.size() == 100);
  REQUIRE(d.train[0].cam.width == 50);
  // camera_angle_x 0.6911: fx = 0.5 * 400 / tan(0.3456) = 555.6 at 400 px.
  CHECK(d.train[0].cam.fx == Approx(555.555f * 0.125f).epsilon(1e-3));
  // Cameras sit about 4 units from the origin, looking at it.
  auto c = d.train[0].cam.center();
  CHECK(std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2]) == Approx(4.03).epsilon(0.02));
  const auto& R = d.train[0].cam.R;
  float zc = R[6] * 0 + R[7] * 0 + R[8] * 0 + d.train[0].cam.t[2];  // depth of the origin
  CHECK(zc > 3.5f);
  d.test.resize(3);
  TrainOptions o;
  o.iters = 150;
  o.init_points = 3000;
  o.densify_from = 100;
  o.sh_degree = 1;
  Trainer t(gpu::default_context(), d, o);
  auto [p0, s0] = t.evaluate(d.test);
  for (uint32_t i = 0; i < o.iters; ++i) t.step();
  auto [p1, s1] = t.evaluate(d.test);
  INFO("val PSNR " << p0 << " -> " << p1 << ", SSIM " << s0 << " -> " << s1);
  CHECK(p1 > p0 + 3.0);
  CHECK(s1 > s0);
}

TEST_CASE("splat transforms loader names the file and field on bad input", "[splat][dataset]") {
  auto dir = px::test::scratch("splat-bad-transforms");
  std::ofstream(dir / "transforms_train.json") << R"({"frames": [{"file_path": "./nope"}]})";
  CHECK_THROWS_WITH(load_transforms(dir.string(), 1.f, false),
                    Catch::Contains("transforms_train.json") && Catch::Contains("transform_matrix"));
  std::ofstream(dir / "transforms_train.json") << "{ not json";
  CHECK_THROWS_WITH(load_transforms(dir.string(), 1.f, false), Catch::Contains("not valid JSON"));
  std::filesystem::remove_all(dir);
}
