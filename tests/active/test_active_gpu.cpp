// GPU decode kernels against the CPU references on awkward sizes.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <random>

#include "active/decode_gpu.h"
#include "core/error.h"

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
        cap[k].at(x, 0) = float(0.5 + 0.4 * std::cos(2 * M_PI * col / period + 2 * M_PI * k / steps)) + noise(rng);
      const unsigned h = unsigned(std::floor(2 * col / period));
      for (int b = 0; b < bits; ++b) cap[steps + b].at(x, 0) = ((h ^ (h >> 1)) >> (bits - 1 - b)) & 1u ? 0.9f : 0.1f;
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
