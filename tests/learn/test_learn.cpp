#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "core/colormap.h"
#include "core/error.h"
#include "gpu/context.h"
#include "io/image_io.h"
#include "learn/adam.h"
#include "learn/metrics.h"
#include "test_util.h"

using namespace px;

TEST_CASE("GPU Adam matches a CPU reference over several steps", "[learn]") {
  auto& ctx = gpu::default_context();
  for (uint64_t n : {1ull, 7ull, 1023ull, 65537ull}) {
    std::mt19937 rng{uint32_t(n)};
    std::normal_distribution<float> d;
    std::vector<float> p(n), g(n);
    for (auto& x : p) x = d(rng);
    gpu::Buffer bp(ctx, n * 4), bg(ctx, n * 4);
    bp.upload(p);
    learn::AdamOptions opt{0.01f, 0.9f, 0.99f, 1e-15f};
    learn::Adam adam(ctx, n, opt);
    std::vector<double> ref(p.begin(), p.end()), m(n, 0), v(n, 0);
    for (int t = 1; t <= 5; ++t) {
      for (auto& x : g) x = d(rng);
      bg.upload(g);
      gpu::Stream s(ctx);
      adam.step(s, bp, bg, true);
      s.submit_and_wait();
      for (uint64_t i = 0; i < n; ++i) {
        m[i] = 0.9 * m[i] + 0.1 * g[i];
        v[i] = 0.99 * v[i] + 0.01 * double(g[i]) * g[i];
        double mh = m[i] / (1 - std::pow(0.9, t)), vh = v[i] / (1 - std::pow(0.99, t));
        ref[i] -= 0.01 * mh / (std::sqrt(vh) + 1e-15);
      }
      auto zero = bg.download<float>(n);
      REQUIRE(std::all_of(zero.begin(), zero.end(), [](float x) { return x == 0.f; }));
    }
    auto got = bp.download<float>(n);
    for (uint64_t i = 0; i < n; ++i) REQUIRE(got[i] == Approx(ref[i]).margin(1e-5));
  }
}

TEST_CASE("Adam resize keeps moments of kept entries", "[learn]") {
  auto& ctx = gpu::default_context();
  learn::Adam adam(ctx, 4);
  gpu::Buffer p(ctx, 16), g(ctx, 16);
  p.upload(std::vector<float>{1, 2, 3, 4});
  g.upload(std::vector<float>{1, 1, 1, 1});
  gpu::Stream s(ctx);
  adam.step(s, p, g, false);
  adam.resize(s, 6);
  s.submit_and_wait();
  auto m = adam.first_moment().download<float>(6);
  REQUIRE(m[0] == Approx(0.1f));
  REQUIRE(m[3] == Approx(0.1f));
  REQUIRE(m[4] == 0.f);
  REQUIRE(m[5] == 0.f);
  REQUIRE_THROWS_AS(learn::Adam(ctx, 4, {-1.f}), Error);
}

TEST_CASE("PSNR of known differences", "[learn]") {
  ImageF a(16, 16, 3, 0.5f), b(16, 16, 3, 0.5f);
  REQUIRE(std::isinf(learn::psnr(a, b)));
  for (size_t i = 0; i < b.size(); ++i) b.data()[i] += 0.1f;  // MSE 0.01 -> 20 dB
  REQUIRE(learn::psnr(a, b) == Approx(20.0).margin(1e-4));
  REQUIRE_THROWS_AS(learn::psnr(a, ImageF(8, 8, 3)), Error);
}

// Direct 2D-window SSIM, independent of the separable implementation.
static double ssim_direct(const ImageF& a, const ImageF& b) {
  double g[11][11], s = 0;
  for (int i = 0; i < 11; ++i)
    for (int j = 0; j < 11; ++j) s += g[i][j] = std::exp(-((i - 5) * (i - 5) + (j - 5) * (j - 5)) / 4.5);
  double total = 0;
  int cnt = 0;
  for (int c = 0; c < a.channels(); ++c)
    for (int y = 0; y + 11 <= a.height(); ++y)
      for (int x = 0; x + 11 <= a.width(); ++x) {
        double mx = 0, my = 0, xx = 0, yy = 0, xy = 0;
        for (int i = 0; i < 11; ++i)
          for (int j = 0; j < 11; ++j) {
            double w = g[i][j] / s, p = a.at(x + j, y + i, c), q = b.at(x + j, y + i, c);
            mx += w * p, my += w * q, xx += w * p * p, yy += w * q * q, xy += w * p * q;
          }
        double c1 = 1e-4, c2 = 9e-4;
        total += ((2 * mx * my + c1) * (2 * (xy - mx * my) + c2)) /
                 ((mx * mx + my * my + c1) * (xx - mx * mx + yy - my * my + c2));
        ++cnt;
      }
  return total / cnt;
}

TEST_CASE("SSIM matches a direct windowed reference", "[learn]") {
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  ImageF a(23, 17, 3), b(23, 17, 3);
  for (size_t i = 0; i < a.size(); ++i) {
    a.data()[i] = u(rng);
    b.data()[i] = std::clamp(a.data()[i] + 0.2f * (u(rng) - 0.5f), 0.f, 1.f);
  }
  REQUIRE(learn::ssim(a, a) == Approx(1.0));
  double s = learn::ssim(a, b);
  REQUIRE(s < 0.99);
  REQUIRE(s == Approx(ssim_direct(a, b)).epsilon(1e-9));
}

TEST_CASE("eval_image_dirs composites RGBA and pairs by name", "[learn]") {
  auto dir = test::scratch("eval");
  std::filesystem::create_directories(dir / "pred");
  std::filesystem::create_directories(dir / "gt");
  ImageU8 gt(16, 16, 4, 0), pred(16, 16, 3, 255);  // transparent gt == white over white bg
  io::write_png((dir / "gt/r_0.png").string(), gt);
  io::write_png((dir / "pred/r_0.png").string(), pred);
  auto white = learn::eval_image_dirs((dir / "pred").string(), (dir / "gt").string(), 1.f);
  REQUIRE(white.size() == 1);
  REQUIRE(std::isinf(white[0].psnr));
  auto black = learn::eval_image_dirs((dir / "pred").string(), (dir / "gt").string(), 0.f);
  REQUIRE(black[0].psnr == Approx(0.0).margin(1e-6));
  // Error maps: white against black is an error of 1, the ramp's top colour.
  auto maps = dir / "maps";
  learn::eval_image_dirs((dir / "pred").string(), (dir / "gt").string(), 0.f, maps.string());
  ImageU8 m = io::read_image_u8((maps / "r_0_error.png").string());
  ImageU8 top = colorize(ImageF(1, 1, 1, 1.f), 0.f, learn::kErrorMapMax);
  REQUIRE(m.width() == 16);
  REQUIRE(m.channels() == 3);
  for (int c = 0; c < 3; ++c) REQUIRE(m.at(7, 9, c) == top.at(0, 0, c));
  std::filesystem::remove_all(maps);
  io::write_png((dir / "pred/r_1.png").string(), pred);
  REQUIRE_THROWS_WITH(
      learn::eval_image_dirs((dir / "pred").string(), (dir / "gt").string(), 1.f, maps.string()),
      Catch::Contains("r_1"));
  REQUIRE(!std::filesystem::exists(maps));  // no partial output
  std::filesystem::remove_all(dir);
}
