#include <catch2/catch.hpp>

#include <cmath>

#include "geometry/orbit.h"

using namespace px::geometry;

TEST_CASE("robust_centre ignores a few outliers and a dense part", "[geometry]") {
  std::vector<Point3f> pts;
  // A 2 x 2 x 2 box of points around (1, 2, 3), denser in its bottom layer.
  for (int i = 0; i <= 10; ++i)
    for (int j = 0; j <= 10; ++j)
      for (int k = 0; k <= 10; ++k)
        for (int rep = 0; rep < (k == 0 ? 5 : 1); ++rep)
          pts.push_back({0.f + 0.2f * i, 1.f + 0.2f * j, 2.f + 0.2f * k});
  for (int f = 0; f < 20; ++f) pts.push_back({100.f, -50.f, 80.f});  // floaters
  Point3f c;
  float r90;
  robust_centre(pts, c, r90);
  REQUIRE(c[0] == Approx(1.f).margin(0.11));
  REQUIRE(c[1] == Approx(2.f).margin(0.11));
  REQUIRE(c[2] == Approx(3.f).margin(0.21));  // the median sits lower, at 2.6
  REQUIRE(r90 > 1.f);
  REQUIRE(r90 < 2.f);
}

TEST_CASE("orbit_eyes circle the centre at the radius and elevation", "[geometry]") {
  const Point3f c = {1, -2, 0.5f};
  for (int up : {1, 2}) {
    auto eyes = orbit_eyes(c, 3.f, 30.f, 8, up);
    REQUIRE(eyes.size() == 8);
    for (size_t k = 0; k < eyes.size(); ++k) {
      Point3f d = {eyes[k][0] - c[0], eyes[k][1] - c[1], eyes[k][2] - c[2]};
      REQUIRE(std::hypot(d[0], d[1], d[2]) == Approx(3.f));
      REQUIRE(d[up] == Approx(1.5f));  // 3 sin 30
    }
    REQUIRE(eyes[0][0] - c[0] == Approx(3.f * std::cos(3.14159265f / 6)));  // frame 0 on +x
    const int side = up == 2 ? 1 : 2;
    REQUIRE(eyes[2][side] - c[side] == Approx(3.f * std::cos(3.14159265f / 6)));  // a quarter turn on
  }
  // A sphere of radius 1 fills a 90-degree view from 1.25 away, with the margin.
  REQUIRE(orbit_radius(1.f, 90.f) == Approx(1.25f));
}
