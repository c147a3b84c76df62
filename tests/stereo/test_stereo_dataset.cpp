// Accuracy regression on Middlebury 2003 teddy/cones (max-disp 64, GT = disp2/4,
// default options, dense output). Bounds sit a little above the measured
// values recorded in docs/benchmarks.md; OpenCV SGBM scores 24-27 % here.
#include <catch2/catch.hpp>

#include <stb/stb_image.h>

#include "gpu/context.h"
#include "io/image_io.h"
#include "stereo/geometry.h"
#include "stereo/stereo.h"
#include "test_util.h"

using namespace px;

TEST_CASE("Middlebury 2003 accuracy does not regress", "[stereo][dataset]") {
  auto& ctx = gpu::default_context();
  stereo::Matcher m(ctx);
  struct Scene {
    const char* name;
    double max_bad2, max_bad1;
  };
  for (Scene sc : {Scene{"teddy", 0.080, 0.135}, Scene{"cones", 0.090, 0.105}}) {
    std::string dir = test::data(std::string("stereo/middlebury2003/") + sc.name);
    ImageU8 L = io::read_image_u8(dir + "/im2.png"), R = io::read_image_u8(dir + "/im6.png");
    ImageU8 g = io::read_image_u8(dir + "/disp2.pgm", 1);
    ImageF gt(g.width(), g.height(), 1);
    for (size_t i = 0; i < g.pixels(); ++i) gt.data()[i] = g.data()[i] ? g.data()[i] / 4.0f : NAN;
    stereo::Options o;
    o.max_disp = 64;
    stereo::Result r = m.match(L, R, o);
    stereo::Eval e = stereo::evaluate(r.disparity, gt);
    INFO(sc.name << ": bad-1 " << 100 * e.all.bad[1] << " %, bad-2 " << 100 * e.all.bad[2] << " %, invalid "
                 << 100 * e.all.invalid << " %");
    CHECK(e.all.invalid < 0.001);
    CHECK(e.all.bad[2] < sc.max_bad2);
    CHECK(e.all.bad[1] < sc.max_bad1);
  }
}
