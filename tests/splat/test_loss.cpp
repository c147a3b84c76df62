#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "gpu/context.h"
#include "gpu/stream.h"
#include "splat/renderer.h"

using namespace px;

namespace {
// D-SSIM reference in double: weight * (1 - mean SSIM), 11x11 Gaussian window
// sigma 1.5 with zero padding ("same" size, the reference trainer's), rgb of [P][4].
double dssim_ref(const std::vector<double>& x, const std::vector<double>& y, int W, int H, double weight) {
  double g[11], gs = 0;
  for (int i = 0; i < 11; ++i) gs += g[i] = std::exp(-(i - 5) * (i - 5) / (2 * 1.5 * 1.5));
  for (double& v : g) v /= gs;
  double total = 0;
  for (int c = 0; c < 3; ++c)
    for (int py = 0; py < H; ++py)
      for (int px = 0; px < W; ++px) {
        double m[5] = {0, 0, 0, 0, 0};
        for (int dy = -5; dy <= 5; ++dy)
          for (int dx = -5; dx <= 5; ++dx) {
            int xx = px + dx, yy = py + dy;
            if (xx < 0 || yy < 0 || xx >= W || yy >= H) continue;
            double w = g[dx + 5] * g[dy + 5];
            double a = x[(size_t(yy) * W + xx) * 4 + c], b = y[(size_t(yy) * W + xx) * 4 + c];
            m[0] += w * a, m[1] += w * b, m[2] += w * a * a, m[3] += w * b * b, m[4] += w * a * b;
          }
        double sxx = m[2] - m[0] * m[0], syy = m[3] - m[1] * m[1], sxy = m[4] - m[0] * m[1];
        const double C1 = 1e-4, C2 = 9e-4;
        total +=
            (2 * m[0] * m[1] + C1) * (2 * sxy + C2) / ((m[0] * m[0] + m[1] * m[1] + C1) * (sxx + syy + C2));
      }
  return weight * (1 - total / (3.0 * W * H));
}
}  // namespace

TEST_CASE("splat D-SSIM gradient matches finite differences of a CPU reference", "[splat][loss]") {
  gpu::Context& ctx = gpu::default_context();
  const int W = 23, H = 14;
  const size_t P = size_t(W) * H;
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> U(0.f, 1.f);
  std::vector<float> x(P * 4), y(P * 4);
  for (size_t i = 0; i < P * 4; ++i) {
    y[i] = U(rng);
    x[i] = std::clamp(y[i] + 0.3f * (U(rng) - 0.5f), 0.f, 1.f);
  }
  gpu::Buffer bx(ctx, P * 16), by(ctx, P * 16), bg(ctx, P * 16), tmp(ctx, P * 60), mom(ctx, P * 60),
      parts(ctx, P * 4);
  bx.upload(x);
  by.upload(y);
  // Both kernel variants (arrays by binding, by address) give the same bits.
  std::vector<float> grad, ps;
  for (int bindings : {0, 1}) {
    gpu::Stream s(ctx);
    s.fill(bg, 0);
    splat::record_dssim(ctx, s, bx, by, bg, tmp, mom, parts, W, H, 0.2f, bindings);
    s.submit_and_wait();
    auto g = bg.download<float>(P * 4);
    auto pp = parts.download<float>(P);
    if (bindings == 0) grad = g, ps = pp;
    else REQUIRE((g == grad && pp == ps));
  }
  std::vector<double> xd(x.begin(), x.end()), yd(y.begin(), y.end());
  double ssum = 0;
  for (float v : ps) ssum += v;
  CHECK(0.2 * (1 - ssum / (3.0 * P)) == Approx(dssim_ref(xd, yd, W, H, 0.2)).epsilon(1e-4));
  double scale = 0;
  std::vector<double> fd;
  std::vector<size_t> idx;
  for (size_t i = 0; i < P * 4; i += 7) {
    if (i % 4 == 3) continue;
    auto xp = xd, xm = xd;
    xp[i] += 1e-5, xm[i] -= 1e-5;
    fd.push_back((dssim_ref(xp, yd, W, H, 0.2) - dssim_ref(xm, yd, W, H, 0.2)) / 2e-5);
    idx.push_back(i);
    scale = std::max(scale, std::abs(fd.back()));
  }
  REQUIRE(scale > 1e-6);
  for (size_t k = 0; k < idx.size(); ++k) {
    INFO("element " << idx[k] << " gpu " << grad[idx[k]] << " fd " << fd[k]);
    REQUIRE(std::abs(grad[idx[k]] - fd[k]) <= 2e-3 * scale + 1e-2 * std::abs(fd[k]));
  }
  // Identical images: SSIM 1, zero gradient.
  bx.upload(y);
  gpu::Stream s2(ctx);
  s2.fill(bg, 0);
  splat::record_dssim(ctx, s2, bx, by, bg, tmp, mom, parts, W, H, 0.2f);
  s2.submit_and_wait();
  auto g2 = bg.download<float>(P * 4);
  for (float v : g2) REQUIRE(std::abs(v) < 1e-6f * 1e3f / P);
}
