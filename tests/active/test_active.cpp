// Structured light and ToF against analytic captures with known depth.
#include <catch2/catch.hpp>
#include <cmath>
#include <functional>
#include <random>

#include "active/structured_light.h"
#include "active/tof.h"
#include "core/error.h"

using namespace px;
using namespace px::active;
using geometry::Vec2;
using geometry::Vec3;

namespace {

// Camera pixels see a smooth surface of known depth; the projector column
// each pixel sees is computed exactly. The projector is treated as
// continuous (slightly defocused), so no pixel quantisation enters.
struct Scene {
  ProjectorCamera rig;
  int w = 160, h = 120;
  double period = 16;
  ImageF depth, column;
  Scene() : depth(160, 120, 1), column(160, 120, 1) {
    rig.camera.width = w, rig.camera.height = h;
    rig.camera.k = {150, 150, 79.5, 59.5};
    rig.camera.d.c = {-0.05, 0.01, 0, 0, 0, 0, 0, 0};
    rig.projector = {400, 400, 255.5, 191.5};  // 512 x 384
    // Projector 0.2 to the right, turned back towards the camera's view.
    rig.R = geometry::rodrigues(Vec3(0.01, 0.15, 0.005));
    rig.T = Vec3(-0.2, 0.01, 0.02);
  }
  // Z(x', y') over normalised camera coordinates, or per pixel.
  void set_depth(const std::function<double(int, int, const Vec2&)>& Z) {
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const double z = Z(x, y, rig.camera.unproject(Vec2(x, y)));
        depth.at(x, y) = float(z);
        column.at(x, y) = float(column_at(x, y, z));
      }
  }
  double column_at(int x, int y, double z) const {
    const Vec2 n = rig.camera.unproject(Vec2(x, y));
    const Vec3 Xp = rig.R * Vec3(n.x() * z, n.y() * z, z) + rig.T;
    return rig.projector.fx * Xp.x() / Xp.z() + rig.projector.cx;
  }
  std::vector<ImageF> capture(int steps, int bits, double noise, unsigned seed = 1) const {
    std::mt19937 rng(seed);
    std::normal_distribution<double> nd(0, noise);
    std::vector<ImageF> out;
    for (int k = 0; k < steps + bits; ++k) {
      ImageF im(w, h, 1);
      for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x) {
          const double u = column.at(x, y), albedo = 0.6 + 0.3 * std::sin(0.05 * x + 0.03 * y);
          double p;
          if (k < steps) {
            p = 0.5 + 0.5 * std::cos(2 * M_PI * u / period + 2 * M_PI * k / steps);
          } else {
            const unsigned hh = unsigned(std::floor(2 * u / period));
            p = ((hh ^ (hh >> 1)) >> (bits - 1 - (k - steps))) & 1u;
          }
          im.at(x, y) = float(0.05 + albedo * p + (noise > 0 ? nd(rng) : 0));
        }
      out.push_back(std::move(im));
    }
    return out;
  }
};

double bump(int, int, const Vec2& n) {
  return 1.0 + 0.3 * n.x() + 0.12 * std::exp(-(n.x() * n.x() + n.y() * n.y()) / 0.04);
}

}  // namespace

TEST_CASE("sl patterns: counts, range, one Gray bit changes per half period") {
  PatternOptions o;
  o.width = 100, o.height = 3, o.period = 10, o.steps = 5;
  const auto p = make_patterns(o);
  REQUIRE(o.gray_bits() == 5);  // 20 half periods
  REQUIRE(p.size() == 10);
  for (const auto& im : p)
    for (size_t i = 0; i < im.size(); ++i) REQUIRE((im.data()[i] >= 0 && im.data()[i] <= 1));
  auto code = [&](int x) {
    unsigned c = 0;
    for (int b = 0; b < 5; ++b) c = c << 1 | unsigned(p[5 + b].at(x, 0) > 0.5f);
    return c;
  };
  for (int x = 1; x < 100; ++x) {
    const unsigned d = code(x) ^ code(x - 1);
    REQUIRE((d == 0 || (d & (d - 1)) == 0));
    REQUIRE((d != 0) == (x % 5 == 0));
  }
  o.steps = 2;
  CHECK_THROWS_AS(make_patterns(o), Error);
}

TEST_CASE("sl decode: projected patterns decode to the column, any N") {
  for (int steps : {3, 4, 5, 8}) {
    PatternOptions o;
    o.width = 300, o.height = 2, o.period = 24, o.steps = steps;
    const auto p = make_patterns(o);
    const Decoded d = decode(p, {steps, 24, o.gray_bits(), 0.01f});
    for (int x = 0; x < 300; ++x) {
      INFO("steps " << steps << " x " << x);
      REQUIRE(phase_to_column(d.unwrapped.at(x, 1), 24) == Approx(x).margin(1e-3));
      REQUIRE(d.modulation.at(x, 1) == Approx(0.5).margin(1e-5));
      REQUIRE(d.offset.at(x, 1) == Approx(0.5).margin(1e-5));
    }
  }
  CHECK_THROWS_AS(decode({ImageF(4, 4, 1)}, {4, 16, 0}), Error);
}

TEST_CASE("sl depth: triangulation, noise-free exact and noisy within the predicted bound") {
  Scene s;
  s.set_depth(bump);
  const int steps = 4;
  PatternOptions po;
  po.width = 512, po.period = s.period;
  const int bits = po.gray_bits();
  const DecodeOptions dopt{steps, s.period, bits, 0.05f};
  {
    const Decoded d = decode(s.capture(steps, bits, 0), dopt);
    const ImageF z = depth_from_phase(d.unwrapped, s.period, s.rig);
    double worst = 0;
    for (int y = 0; y < s.h; ++y)
      for (int x = 0; x < s.w; ++x) {
        REQUIRE(std::isfinite(z.at(x, y)));
        // No 2 pi errors: the column is right to a tiny fraction of a period.
        REQUIRE(std::abs(phase_to_column(d.unwrapped.at(x, y), s.period) - s.column.at(x, y)) < 1e-3);
        worst = std::max(worst, double(std::abs(z.at(x, y) - s.depth.at(x, y))));
      }
    CHECK(worst < 1e-4);
  }
  const double sigma = 0.01;
  const Decoded d = decode(s.capture(steps, bits, sigma, 9), dopt);
  const ImageF z = depth_from_phase(d.unwrapped, s.period, s.rig);
  double err2 = 0, pred2 = 0;
  for (int y = 0; y < s.h; ++y)
    for (int x = 0; x < s.w; ++x) {
      const double col_err = phase_to_column(d.unwrapped.at(x, y), s.period) - s.column.at(x, y);
      REQUIRE(std::abs(col_err) < s.period / 4);  // no 2 pi jumps under noise
      // Predicted: sigma_phi = sqrt(2/N) sigma / B, mapped through dZ/du_p.
      const double zt = s.depth.at(x, y);
      const double dudz = (s.column_at(x, y, zt + 1e-4) - s.column_at(x, y, zt - 1e-4)) / 2e-4;
      const double sphi = std::sqrt(2.0 / steps) * sigma / d.modulation.at(x, y);
      const double sz = sphi * s.period / (2 * M_PI) / std::abs(dudz);
      pred2 += sz * sz;
      err2 += std::pow(z.at(x, y) - zt, 2);
    }
  const double rms = std::sqrt(err2 / (s.w * s.h)), pred = std::sqrt(pred2 / (s.w * s.h));
  INFO("rms " << rms << " predicted " << pred);
  CHECK(rms < 1.25 * pred);
  CHECK(rms > 0.75 * pred);
}

TEST_CASE("sl height: reference-plane phase-to-height") {
  // Camera and projector parallel, projector d to the right, plane at L.
  const double L = 1.2, d = 0.15, fxp = 400, period = 16;
  Scene ref;
  ref.rig.R.setIdentity();
  ref.rig.T = Vec3(-d, 0, 0);
  ref.rig.camera.d = {};
  ref.rig.projector = {fxp, fxp, 255.5, 191.5};
  Scene obj = ref;
  auto hgt = [](int x, int y) {
    return 0.1 * std::exp(-std::pow((x - 80) / 30.0, 2) - std::pow((y - 60) / 25.0, 2));
  };
  ref.set_depth([&](int, int, const Vec2&) { return L; });
  obj.set_depth([&](int x, int y, const Vec2&) { return L - hgt(x, y); });
  ImageF truth(ref.w, ref.h, 1);
  for (int y = 0; y < ref.h; ++y)
    for (int x = 0; x < ref.w; ++x) truth.at(x, y) = float(hgt(x, y));
  PatternOptions po;
  po.width = 512, po.period = period;
  const DecodeOptions dopt{4, period, po.gray_bits(), 0.05f};
  const ImageF pr = decode(ref.capture(4, po.gray_bits(), 0), dopt).unwrapped;
  const ImageF pobj = decode(obj.capture(4, po.gray_bits(), 0), dopt).unwrapped;
  const ImageF hmap = height_from_phase(pobj, pr, {L, d, fxp / (period * L)});
  double worst = 0;
  for (int y = 0; y < ref.h; ++y)
    for (int x = 0; x < ref.w; ++x) worst = std::max(worst, double(std::abs(hmap.at(x, y) - truth.at(x, y))));
  CHECK(worst < 1e-4);
  CHECK_THROWS_AS(height_from_phase(pobj, ImageF(3, 3, 1), {L, d, 1}), Error);
}

namespace {
std::vector<ImageF> tof_capture(const ImageF& depth, double f, const ImageF& amp, double noise,
                                unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> nd(0, noise);
  std::vector<ImageF> q(4, ImageF(depth.width(), depth.height(), 1));
  for (int y = 0; y < depth.height(); ++y)
    for (int x = 0; x < depth.width(); ++x) {
      const double phi = 4 * M_PI * f * depth.at(x, y) / kLightSpeed;
      for (int k = 0; k < 4; ++k)
        q[k].at(x, y) = float(0.5 + amp.at(x, y) * std::cos(phi - k * M_PI / 2) + (noise > 0 ? nd(rng) : 0));
    }
  return q;
}
}  // namespace

TEST_CASE("tof: 4-phase demodulation and dual-frequency unwrapping") {
  const double f1 = 100e6, f2 = 80e6;  // 1.499 m and 1.874 m; together 7.49 m
  ImageF depth(200, 50, 1), amp(200, 50, 1, 0.3f);
  for (int y = 0; y < 50; ++y)
    for (int x = 0; x < 200; ++x) depth.at(x, y) = float(0.05 + 7.3 * (x + 200 * y) / 10000.0);
  const ToFFrame a = demodulate4(tof_capture(depth, f1, amp, 0, 1), f1);
  const ToFFrame b = demodulate4(tof_capture(depth, f2, amp, 0, 2), f2);
  const ImageF u = unwrap_dual(a.depth, b.depth, {f1, f2, 0});
  for (int y = 0; y < 50; ++y)
    for (int x = 0; x < 200; ++x) {
      REQUIRE(a.amplitude.at(x, y) == Approx(0.3).margin(1e-5));
      REQUIRE(a.offset.at(x, y) == Approx(0.5).margin(1e-5));
      REQUIRE(std::fmod(depth.at(x, y), unambiguous_range(f1)) == Approx(a.depth.at(x, y)).margin(1e-4));
      REQUIRE(u.at(x, y) == Approx(depth.at(x, y)).margin(1e-4));
    }
  // Noise: sigma_phi = sigma / (sqrt(2) A); no unwrapping errors.
  const double sigma = 0.01;
  const ToFFrame an = demodulate4(tof_capture(depth, f1, amp, sigma, 3), f1);
  const ToFFrame bn = demodulate4(tof_capture(depth, f2, amp, sigma, 4), f2);
  const ImageF un = unwrap_dual(an.depth, bn.depth, {f1, f2, 0});
  double e2 = 0;
  for (int y = 0; y < 50; ++y)
    for (int x = 0; x < 200; ++x) {
      const double e = un.at(x, y) - depth.at(x, y);
      REQUIRE(std::abs(e) < 0.1);
      e2 += e * e;
    }
  const double s1 = kLightSpeed / (4 * M_PI * f1) * sigma / (std::sqrt(2.0) * 0.3);
  const double s2 = kLightSpeed / (4 * M_PI * f2) * sigma / (std::sqrt(2.0) * 0.3);
  const double pred = 1 / std::sqrt(1 / (s1 * s1) + 1 / (s2 * s2));
  const double rms = std::sqrt(e2 / 10000);
  INFO("rms " << rms << " predicted " << pred);
  CHECK(rms < 1.25 * pred);
  CHECK(rms > 0.75 * pred);
  CHECK_THROWS_AS(demodulate4({depth, depth}, f1), Error);
  CHECK_THROWS_AS(unwrap_dual(a.depth, b.depth, {f1, f1, 0}), Error);
}

TEST_CASE("tof: amplitude mask and flying pixels") {
  const double f = 50e6;
  ImageF depth(40, 20, 1), amp(40, 20, 1, 0.3f);
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 40; ++x) depth.at(x, y) = x < 20 ? 1.0f : 1.8f;
  auto q = tof_capture(depth, f, amp, 0, 1);
  // Column 20 mixes the two surfaces half and half (a pixel straddling the edge).
  const auto qa = tof_capture(ImageF(1, 1, 1, 1.0f), f, ImageF(1, 1, 1, 0.15f), 0, 1);
  const auto qb = tof_capture(ImageF(1, 1, 1, 1.8f), f, ImageF(1, 1, 1, 0.15f), 0, 1);
  for (int y = 0; y < 20; ++y)
    for (int k = 0; k < 4; ++k) q[k].at(20, y) = qa[k].at(0, 0) + qb[k].at(0, 0) - 0.5f;
  amp.at(5, 5) = 0.001f;
  for (int k = 0; k < 4; ++k) q[k].at(5, 5) = 0.5f + 0.001f * std::cos(1.0f - k * float(M_PI) / 2);
  ToFFrame t = demodulate4(q, f);
  const float mixed = t.depth.at(20, 3);
  REQUIRE(mixed > 1.1f);
  REQUIRE(mixed < 1.7f);
  mask_low_amplitude(t.depth, t.amplitude, 0.01f);
  CHECK(std::isnan(t.depth.at(5, 5)));
  const int removed = filter_flying_pixels(t.depth);
  CHECK(removed == 20);
  for (int y = 0; y < 20; ++y) {
    CHECK(std::isnan(t.depth.at(20, y)));
    CHECK(t.depth.at(19, y) == Approx(1.0).margin(1e-4));
    CHECK(t.depth.at(21, y) == Approx(1.8).margin(1e-4));
  }
}

TEST_CASE("dtof: histogram peak to depth") {
  std::mt19937 rng(11);
  const double bin = 100e-12;
  double worst = 0;
  for (double d : {0.7, 3.37, 8.123, 12.5}) {
    Histogram h;
    h.bin_s = bin;
    h.counts.resize(1000);
    const double t = 2 * d / kLightSpeed, sig = 200e-12;
    for (size_t i = 0; i < h.counts.size(); ++i) {
      const double tc = (i + 0.5) * bin;
      const double mean =
          2.0 + 300 * bin / (sig * std::sqrt(2 * M_PI)) * std::exp(-0.5 * std::pow((tc - t) / sig, 2));
      h.counts[i] = std::poisson_distribution<int>(mean)(rng);
    }
    const DToFResult r = dtof_depth(h);
    INFO("depth " << d);
    REQUIRE(std::isfinite(r.depth));
    CHECK(r.ambient == Approx(2).margin(1));
    worst = std::max(worst, std::abs(r.depth - d));
  }
  CHECK(worst < 0.5 * kLightSpeed * bin / 2);  // half a bin
  Histogram flat;
  flat.counts.assign(100, 3.0);
  CHECK(std::isnan(dtof_depth(flat).depth));
}
