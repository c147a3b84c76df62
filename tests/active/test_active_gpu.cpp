// GPU decode kernels against the CPU references on awkward sizes.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <random>

#include "active/decode_gpu.h"
#include "core/error.h"
#include "test_util.h"

using namespace px;
using namespace px::active;

namespace {
double circular(double a, double b) {
  const double d = std::fmod(std::abs(a - b), 2 * M_PI);
  return std::min(d, 2 * M_PI - d);
}
}  // namespace

TEST_CASE("sl decode: GPU matches CPU", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  std::mt19937 rng(2);
  std::normal_distribution<float> noise(0, 0.01f);
  const double period = 16;
  for (int n : {1, 7, 1023, 65537}) {
    const int steps = n % 2 ? 5 : 4, bits = 14;
    // A phase ramp of n pixels (several periods), with noise and a dark pixel.
    std::vector<ImageF> cap(steps + bits, ImageF(n, 1, 1));
    for (int x = 0; x < n; ++x) {
      const double col = 0.3 + x * 0.61;
      for (int k = 0; k < steps; ++k)
        cap[k].at(x, 0) =
            float(0.5 + 0.4 * std::cos(2 * M_PI * col / period + 2 * M_PI * k / steps)) + noise(rng);
      const unsigned h = unsigned(std::floor(2 * col / period));
      for (int b = 0; b < bits; ++b)
        cap[steps + b].at(x, 0) = ((h ^ (h >> 1)) >> (bits - 1 - b)) & 1u ? 0.9f : 0.1f;
    }
    if (n > 3)
      for (int k = 0; k < steps; ++k) cap[k].at(3, 0) = 0.2f + 0.001f * k;
    const DecodeOptions o{steps, period, bits, 0.05f};
    const Decoded c = decode(cap, o), g = decode_gpu(ctx, cap, o);
    INFO("n " << n);
    for (int x = 0; x < n; ++x) {
      REQUIRE(circular(g.wrapped.at(x, 0), c.wrapped.at(x, 0)) < 1e-4);
      REQUIRE(g.modulation.at(x, 0) == Approx(c.modulation.at(x, 0)).margin(1e-5));
      REQUIRE(g.offset.at(x, 0) == Approx(c.offset.at(x, 0)).margin(1e-5));
      const float cu = c.unwrapped.at(x, 0), gu = g.unwrapped.at(x, 0);
      REQUIRE(std::isnan(cu) == std::isnan(gu));
      if (!std::isnan(cu)) REQUIRE(std::abs(gu - cu) < 1e-3 + 4e-7 * std::abs(cu));
    }
    if (n > 3) CHECK(std::isnan(g.unwrapped.at(3, 0)));
    // Per-pixel kernels without atomics: reruns are bit-identical.
    const Decoded again = decode_gpu(ctx, cap, o);
    CHECK(std::memcmp(again.unwrapped.data(), g.unwrapped.data(), n * sizeof(float)) == 0);
    CHECK(std::memcmp(again.modulation.data(), g.modulation.data(), n * sizeof(float)) == 0);
  }
}

TEST_CASE("tof decode: GPU matches CPU", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.05f, 1.f);
  for (int n : {1, 7, 1023, 65537}) {
    std::vector<ImageF> q(4, ImageF(n, 1, 1));
    for (auto& im : q)
      for (int x = 0; x < n; ++x) im.at(x, 0) = u(rng);
    const ToFFrame c = demodulate4(q, 60e6), g = demodulate4_gpu(ctx, q, 60e6);
    INFO("n " << n);
    for (int x = 0; x < n; ++x) {
      REQUIRE(circular(g.phase.at(x, 0), c.phase.at(x, 0)) < 1e-4);
      REQUIRE(g.amplitude.at(x, 0) == Approx(c.amplitude.at(x, 0)).margin(1e-5));
      REQUIRE(g.offset.at(x, 0) == Approx(c.offset.at(x, 0)).margin(1e-5));
      REQUIRE(g.depth.at(x, 0) == Approx(g.phase.at(x, 0) * kLightSpeed / (4 * M_PI * 60e6)).epsilon(1e-5));
    }
  }
  CHECK_THROWS_AS(demodulate4_gpu(ctx, {ImageF(2, 2, 1)}, 60e6), Error);
}

TEST_CASE("sl decode: fused GPU depth and height match the CPU references", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  const double period = 16;
  const int steps = 4, bits = 8;
  // Without and with projector distortion (curved columns).
  const geometry::Distortion pdist[2] = {{}, geometry::Distortion::opencv(-0.12, 0.05, 0.002, -0.0015, 0.01)};
  for (const geometry::Distortion& pd : pdist)
    for (auto [w, h] : {std::pair{1, 1}, {7, 1}, {33, 31}, {257, 255}}) {
      ProjectorCamera rig;
      rig.projector_distortion = pd;
      rig.camera.width = w, rig.camera.height = h;
      rig.camera.k = {0.8 * w + 1, 0.8 * w + 1, 0.5 * (w - 1), 0.5 * (h - 1)};
      rig.camera.d.c = {-0.05, 0.01, 0.001, -0.001, 0, 0, 0, 0};
      rig.projector = {400, 400, 255.5, 191.5};
      rig.R = geometry::rodrigues(geometry::Vec3(0.01, 0.15, 0.005));
      rig.T = geometry::Vec3(-0.2, 0.01, 0.02);
      // A tilted plane at about 1 m; captures of its exact projector columns.
      std::vector<ImageF> cap(steps + bits, ImageF(w, h, 1));
      ImageF ref(w, h, 1), truth(w, h, 1);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const geometry::Vec2 n = rig.camera.unproject(geometry::Vec2(x, y));
          const double z = 1 + 0.2 * n.x();
          const geometry::Vec3 q = rig.R * geometry::Vec3(n.x() * z, n.y() * z, z) + rig.T;
          const double col =
              rig.projector.fx * pd.distort({q.x() / q.z(), q.y() / q.z()}).x() + rig.projector.cx;
          truth.at(x, y) = float(z);
          for (int k = 0; k < steps; ++k)
            cap[k].at(x, y) = float(0.5 + 0.4 * std::cos(2 * M_PI * col / period + 2 * M_PI * k / steps));
          const unsigned hh = unsigned(std::floor(2 * col / period));
          for (int b = 0; b < bits; ++b)
            cap[steps + b].at(x, y) = ((hh ^ (hh >> 1)) >> (bits - 1 - b)) & 1u ? 0.9f : 0.1f;
          ref.at(x, y) = float(2 * M_PI * (col - 3 - 0.01 * x) / period);
        }
      const ReferencePlane plane{1.0, 0.2, 12.5};
      const SlResult g = decode_gpu(ctx, cap, {steps, period, bits, 0.05f}, {&rig, &ref, plane});
      const ImageF cd = depth_from_phase(g.phase.unwrapped, period, rig);
      const ImageF ch = height_from_phase(g.phase.unwrapped, ref, plane);
      INFO(w << "x" << h << ", projector k1 " << pd.c[0]);
      for (size_t i = 0; i < cd.size(); ++i) {
        REQUIRE(std::isnan(g.depth.data()[i]) == std::isnan(cd.data()[i]));
        REQUIRE(std::isfinite(cd.data()[i]));
        REQUIRE(std::abs(cd.data()[i] - truth.data()[i]) <
                2e-5 * truth.data()[i]);  // the phase's float rounding
        REQUIRE(std::abs(g.depth.data()[i] - cd.data()[i]) < 1e-5 * cd.data()[i]);
        REQUIRE(std::isfinite(ch.data()[i]));
        REQUIRE(std::abs(g.height.data()[i] - ch.data()[i]) < 1e-5 * std::abs(ch.data()[i]) + 1e-6);
      }
      // Cut into row chunks (as images beyond one binding are): the same bits.
      const uint64_t row = uint64_t(w) * (steps + bits) * 4;
      const SlResult ch7 =
          decode_gpu(ctx, cap, {steps, period, bits, 0.05f}, {&rig, &ref, plane}, 7 * row + 5);
      for (const auto& [a, b] : {std::pair{&ch7.depth, &g.depth},
                                 {&ch7.height, &g.height},
                                 {&ch7.phase.unwrapped, &g.phase.unwrapped},
                                 {&ch7.phase.modulation, &g.phase.modulation}})
        CHECK(std::memcmp(a->data(), b->data(), a->size() * sizeof(float)) == 0);
      CHECK_THROWS_WITH(decode_gpu(ctx, cap, {steps, period, bits, 0.05f}, {&rig, &ref, plane}, row - 4),
                        Catch::Contains("one row"));
      // Without geometry the fused outputs stay empty and the phase is the same.
      const Decoded plain = decode_gpu(ctx, cap, {steps, period, bits, 0.05f});
      CHECK(std::memcmp(plain.unwrapped.data(), g.phase.unwrapped.data(), cd.size() * sizeof(float)) == 0);
    }
}

TEST_CASE("tof depth: fused GPU chain matches the CPU references", "[gpu]") {
  gpu::Context& ctx = gpu::default_context();
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0, 0.002);
  const double f1 = 100e6, f2 = 80e6;
  for (auto [w, h] : {std::pair{1, 1}, {7, 3}, {37, 23}, {257, 255}}) {
    // Two planes (0.4 and 6.9 m, past the single-frequency range) split by a
    // step edge with mixed pixels on it, some at low amplitude.
    std::vector<ImageF> q1(4, ImageF(w, h, 1)), q2(4, ImageF(w, h, 1));
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double z = x < w / 2 ? 0.4 + 0.001 * y : 6.9 - 0.002 * x;
        if (x == w / 2) z = 3.5;  // flying pixel between the two
        const double amp = (x + y) % 11 == 0 ? 0.01 : 0.3;
        for (int k = 0; k < 4; ++k) {
          q1[k].at(x, y) =
              float(0.5 + amp * std::cos(4 * M_PI * f1 * z / kLightSpeed - k * M_PI / 2) + noise(rng));
          q2[k].at(x, y) =
              float(0.5 + amp * std::cos(4 * M_PI * f2 * z / kLightSpeed - k * M_PI / 2) + noise(rng));
        }
      }
    ToFDepthOptions o;
    o.f1 = f1, o.f2 = f2, o.min_amplitude = 0.05f, o.flying = true;
    const ToFDepth c = tof_depth(q1, q2, o), g = tof_depth_gpu(ctx, q1, q2, o);
    INFO(w << "x" << h);
    CHECK(g.flying_removed == c.flying_removed);
    px::test::expect_near(g.depth, c.depth, 1e-4);
    px::test::expect_near(g.first.amplitude, c.first.amplitude, 1e-5, 1.2e-5);
    if (w > 2) CHECK(c.flying_removed > 0);  // the mixed column
    // Cut into 4-row chunks (as frames beyond one binding are): the same bits.
    const ToFDepth ch = tof_depth_gpu(ctx, q1, q2, o, uint64_t(w) * 32 * 6 + 3);
    CHECK(ch.flying_removed == g.flying_removed);
    CHECK(std::memcmp(ch.depth.data(), g.depth.data(), g.depth.size() * sizeof(float)) == 0);
    CHECK(std::memcmp(ch.first.amplitude.data(), g.first.amplitude.data(), g.depth.size() * sizeof(float)) ==
          0);
    CHECK_THROWS_WITH(tof_depth_gpu(ctx, q1, q2, o, uint64_t(w) * 32 * 3 - 1), Catch::Contains("exceed"));
    // One frequency, no mask or filter: the wrapped depth.
    o.f2 = 0, o.min_amplitude = 0, o.flying = false;
    const ToFDepth one = tof_depth_gpu(ctx, q1, {}, o);
    CHECK(std::memcmp(one.depth.data(), one.first.depth.data(), c.depth.size() * sizeof(float)) == 0);
  }
  ToFDepthOptions bad;
  bad.f1 = 100e6, bad.f2 = 80e6;
  CHECK_THROWS_AS(tof_depth_gpu(ctx, std::vector<ImageF>(4, ImageF(2, 2, 1)), {}, bad), Error);
}
