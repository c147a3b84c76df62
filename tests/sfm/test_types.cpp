#include <catch2/catch.hpp>

#include "core/error.h"
#include "sfm/types.h"

using namespace px::sfm;

TEST_CASE("sfm camera models round-trip pixels through unproject/project") {
  for (CameraModel m : {CameraModel::simple_pinhole, CameraModel::pinhole, CameraModel::simple_radial,
                        CameraModel::radial, CameraModel::opencv}) {
    Camera c = Camera::make(m, 640, 480, 500);
    REQUIRE(int(c.params.size()) == model_params(m));
    if (m == CameraModel::simple_radial) c.params[3] = -0.1;
    if (m == CameraModel::radial) c.params[3] = -0.1, c.params[4] = 0.02;
    if (m == CameraModel::opencv) c.params[4] = -0.1, c.params[6] = 0.001;
    Vec2 px(37.25, 401.5);
    Vec2 back = c.project(c.unproject(px));
    CHECK((back - px).norm() < 1e-9);
    CHECK(parse_model(model_name(m), "x") == m);
  }
  CHECK_THROWS_WITH(parse_model("FISHEYE", "cams.txt: camera 3"), Catch::Contains("cams.txt: camera 3"));
}
