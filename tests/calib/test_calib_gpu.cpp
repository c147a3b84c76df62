// The GPU rectify kernel against the CPU reference (rectify_map + remap_bilinear).
#include <catch2/catch.hpp>
#include <cstring>
#include <random>

#include "calib/rectify_gpu.h"
#include "synth.h"

using namespace px;
using namespace px::calib;

TEST_CASE("rectify_gpu matches the CPU remap on awkward sizes", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 255);
  for (const auto& [w, h] : {std::pair{1, 1}, std::pair{7, 3}, std::pair{1023, 5}, std::pair{161, 119}}) {
    Camera cam = test::test_camera(w, h);
    cam.d.c[5] = 0.01;  // exercise the rational terms too
    ImageF src(w, h, 1);
    for (size_t i = 0; i < src.size(); ++i) src.data()[i] = u(rng);
    const Mat3 Rr = geometry::rodrigues(Vec3(0.01, -0.02, 0.015));
    Mat34 P = Mat34::Zero();
    P.leftCols<3>() = cam.k.K();
    P(0, 0) *= 0.9, P(1, 1) *= 0.9;
    const int ow = w + 3, oh = h + 1;  // output size differs from the input's
    const ImageF ref = remap_bilinear(src, rectify_map(cam, Rr, P, ow, oh), -1.f);
    const ImageF got = rectify_gpu(ctx, src, cam, Rr, P, ow, oh, -1.f);
    INFO(w << "x" << h);
    REQUIRE(got.width() == ow);
    REQUIRE(got.height() == oh);
    int border_mismatch = 0;
    for (int y = 0; y < oh; ++y)
      for (int x = 0; x < ow; ++x) {
        const float a = ref.at(x, y), b = got.at(x, y);
        // Float vs double source positions may put a pixel on opposite sides
        // of the image edge; anywhere else values agree closely.
        if ((a == -1.f) != (b == -1.f)) {
          ++border_mismatch;
          continue;
        }
        REQUIRE(b == Approx(a).margin(0.05));
      }
    CHECK(border_mismatch <= std::max(1, (ow + oh) / 50));
    const ImageF again = rectify_gpu(ctx, src, cam, Rr, P, ow, oh, -1.f);
    CHECK(std::memcmp(again.data(), got.data(), got.size() * sizeof(float)) == 0);  // bit-identical rerun
  }
  // Colour: each channel as the CPU remap does it.
  const Camera cam = test::test_camera(64, 48);
  ImageF rgb(64, 48, 3);
  for (size_t i = 0; i < rgb.size(); ++i) rgb.data()[i] = u(rng);
  Mat34 P = Mat34::Zero();
  P.leftCols<3>() = cam.k.K();
  const ImageF ref = remap_bilinear(rgb, rectify_map(cam, Mat3::Identity(), P, 64, 48));
  const ImageF got = rectify_gpu(ctx, rgb, cam, Mat3::Identity(), P, 64, 48);
  REQUIRE(got.channels() == 3);
  for (int y = 4; y < 44; ++y)
    for (int x = 4; x < 60; ++x)
      for (int c = 0; c < 3; ++c) REQUIRE(got.at(x, y, c) == Approx(ref.at(x, y, c)).margin(0.05));
  CHECK_THROWS_AS(rectify_gpu(ctx, ImageF(), cam, Mat3::Identity(), P, 4, 4), Error);
}
