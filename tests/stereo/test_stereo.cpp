// Stereo: the GPU SGM against the plain CPU reference (exact, integer costs),
// synthetic planes with known disparity, LR-check invariants, bad inputs.
#include <catch2/catch.hpp>

#include <cmath>
#include <random>

#include "core/error.h"
#include "gpu/context.h"
#include "stereo/stereo.h"
#include "test_util.h"

using namespace px;
using namespace px::stereo;

namespace {

ImageU16 random_image(int w, int h, int c, int maxv, uint32_t seed) {
  std::mt19937 rng(seed);
  ImageU16 im(w, h, c);
  for (size_t i = 0; i < im.size(); ++i) im.data()[i] = uint16_t(rng() % (maxv + 1));
  return im;
}

// Smooth random texture (sum of a few blurred noise octaves), 8-bit.
ImageF texture(int w, int h, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  ImageF t(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) t.at(x, y) = u(rng);
  ImageF b = t;  // 3x3 blur keeps it matchable with subpixel shifts
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      for (int j = -1; j <= 1; ++j)
        for (int i = -1; i <= 1; ++i) s += t.at(std::clamp(x + i, 0, w - 1), std::clamp(y + j, 0, h - 1));
      b.at(x, y) = s / 9;
    }
  return b;
}

float sample(const ImageF& t, float x, int y) {
  x = std::clamp(x, 0.0f, float(t.width() - 1));
  int x0 = std::min(int(x), t.width() - 2);
  float f = x - x0;
  return t.at(x0, y) * (1 - f) + t.at(x0 + 1, y) * f;
}

// A plane d(x, y) = d0 + ax * x + ay * y seen by a rectified pair: the left
// image samples the texture at x, the right at x - d(x, y).
void plane_pair(int w, int h, float d0, float ax, float ay, ImageU16& L, ImageU16& R, ImageF& gt) {
  int pad = 80;
  ImageF t = texture(w + pad, h, 7);
  L = ImageU16(w, h, 1);
  R = ImageU16(w, h, 1);
  gt = ImageF(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float d = d0 + ax * x + ay * y;
      gt.at(x, y) = d;
      L.at(x, y) = uint16_t(std::lround(255 * sample(t, x + pad, y)));
    }
  // Right pixel xr sees the surface point whose left x satisfies xl - d(xl) = xr.
  for (int y = 0; y < h; ++y)
    for (int xr = 0; xr < w; ++xr) {
      float xl = (xr + d0 + ay * y) / (1 - ax);
      R.at(xr, y) = uint16_t(std::lround(255 * sample(t, xl + pad, y)));
    }
}

}  // namespace

TEST_CASE("GPU SGM matches the CPU reference exactly", "[stereo]") {
  auto& ctx = gpu::default_context();
  Matcher m(ctx);
  struct Case {
    int w, h, c, bits, min_d, max_d, paths;
    Cost cost;
    int cw, ch;
  };
  const Case cases[] = {
      {37, 23, 1, 8, 0, 16, 8, Cost::census, 9, 7},  {100, 7, 1, 8, 0, 13, 8, Cost::bt, 9, 7},
      {37, 23, 3, 8, 2, 21, 4, Cost::census, 5, 5},  {29, 31, 1, 16, -3, 9, 16, Cost::census, 7, 7},
      {41, 9, 3, 16, 0, 40, 16, Cost::bt, 9, 7},     {1, 5, 1, 8, 0, 3, 8, Cost::census, 9, 7},
      {64, 3, 1, 8, 5, 70, 8, Cost::census, 9, 7},
  };
  uint32_t seed = 1;
  for (const Case& c : cases) {
    Options o;
    o.cost = c.cost;
    o.min_disp = c.min_d;
    o.max_disp = c.max_d;
    o.paths = c.paths;
    o.census_w = c.cw;
    o.census_h = c.ch;
    int maxv = c.bits == 16 ? 65535 : 255;
    ImageU16 L = random_image(c.w, c.h, c.c, maxv, seed++), R = random_image(c.w, c.h, c.c, maxv, seed++);
    INFO(c.w << "x" << c.h << "x" << c.c << " bits " << c.bits << " d " << c.min_d << ".." << c.max_d << " paths "
              << c.paths << " cost " << int(c.cost));
    Image<int32_t> wta;
    auto ref = reference_sgm(L, R, c.bits, o, &wta);
    Raw raw = m.run_raw(L, R, c.bits, o, true);
    REQUIRE(raw.sum.size() == ref.size());
    size_t diff = 0;
    for (size_t i = 0; i < ref.size(); ++i) diff += raw.sum[i] != ref[i];
    CHECK(diff == 0);
    // WTA (ties -> smallest d) on the same sums: integer part agrees where unique.
    o.subpixel = false;
    o.uniqueness = 0;
    Raw r2 = m.run_raw(L, R, c.bits, o);
    size_t wdiff = 0;
    for (size_t p = 0; p < wta.pixels(); ++p) wdiff += int(r2.disp.data()[p]) != wta.data()[p];
    CHECK(wdiff == 0);
  }
}

TEST_CASE("SGM recovers synthetic planes", "[stereo]") {
  auto& ctx = gpu::default_context();
  Matcher m(ctx);
  struct P {
    float d0, ax, ay;
  };
  for (P p : {P{12.3f, 0, 0}, P{6.0f, 0.05f, 0.02f}}) {
    for (Cost cost : {Cost::census, Cost::bt}) {
      ImageU16 L, R;
      ImageF gt;
      plane_pair(160, 96, p.d0, p.ax, p.ay, L, R, gt);
      Options o;
      o.cost = cost;
      o.max_disp = 32;
      Result r = m.match(L, R, 8, o);
      int n = 0, good = 0;
      double err = 0;
      for (int y = 4; y < 92; ++y)
        for (int x = 40; x < 156; ++x) {
          float d = r.disparity.at(x, y);
          ++n;
          if (!std::isnan(d) && std::fabs(d - gt.at(x, y)) < 1.0f) ++good;
          if (!std::isnan(d)) err += std::fabs(d - gt.at(x, y));
        }
      INFO("plane d0 " << p.d0 << " ax " << p.ax << " cost " << int(cost) << " mean err " << err / n);
      CHECK(good > 0.97 * n);
      CHECK(err / n < 0.5);
    }
  }
}

TEST_CASE("LR check invariants", "[stereo]") {
  auto& ctx = gpu::default_context();
  Matcher m(ctx);
  ImageU16 L, R;
  ImageF gt;
  plane_pair(96, 48, 9.0f, 0, 0, L, R, gt);
  Options o;
  o.max_disp = 24;
  o.uniqueness = 0;
  Raw raw = m.run_raw(L, R, 8, o);
  // A threshold of infinity keeps every pixel that has a right-view partner;
  // tightening it only removes pixels, and survivors agree within the threshold.
  ImageF loose = raw.disp, mid = raw.disp, tight = raw.disp;
  lr_check(loose, raw.disp_r, 1e9f);
  lr_check(mid, raw.disp_r, 1.0f);
  lr_check(tight, raw.disp_r, 0.0f);
  int nl = 0, nm = 0, nt = 0;
  for (size_t i = 0; i < raw.disp.pixels(); ++i) {
    bool a = !std::isnan(loose.data()[i]), b = !std::isnan(mid.data()[i]), c = !std::isnan(tight.data()[i]);
    nl += a;
    nm += b;
    nt += c;
    CHECK((!b || a));
    CHECK((!c || b));
    if (b) {
      int x = int(i % 96), y = int(i / 96);
      int xr = x - int(std::lround(mid.data()[i]));
      CHECK(std::fabs(raw.disp_r.at(xr, y) - mid.data()[i]) <= 1.0f);
    }
  }
  CHECK(nm > 0.85 * raw.disp.pixels());
  CHECK(nl >= nm);
  CHECK(nm >= nt);
  // Swapping the views (mirrored) of an identical pair: every pixel passes.
  ImageF same = m.run_raw(L, L, 8, o).disp;
  Raw rs = m.run_raw(L, L, 8, o);
  lr_check(same, rs.disp_r, 0.0f);
  int ns = 0;
  for (size_t i = 0; i < same.pixels(); ++i) ns += !std::isnan(same.data()[i]);
  CHECK(ns > 0.95 * same.pixels());
}

TEST_CASE("Stereo bad inputs give px::Error", "[stereo]") {
  auto& ctx = gpu::default_context();
  Matcher m(ctx);
  ImageU16 a = random_image(20, 10, 1, 255, 1), b = random_image(21, 10, 1, 255, 2);
  Options o;
  o.max_disp = 8;
  CHECK_THROWS_AS(m.match(a, b, 8, o), Error);
  o.max_disp = 0;
  CHECK_THROWS_AS(m.match(a, a, 8, o), Error);
  o.max_disp = -4;
  CHECK_THROWS_AS(o.check(), Error);
  o.max_disp = 16;
  o.paths = 6;
  CHECK_THROWS_AS(o.check(), Error);
  o.paths = 8;
  o.p2 = 10000;
  CHECK_THROWS_AS(o.check(), Error);
}
