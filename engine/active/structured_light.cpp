#include "active/structured_light.h"

#include <cmath>
#include <limits>

#include "core/error.h"
#include "core/log.h"

namespace px::active {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

void check_same(const std::vector<ImageF>& ims) {
  for (size_t i = 0; i < ims.size(); ++i) {
    if (ims[i].channels() != 1) throw Error(strf("sl decode: capture %zu: expected 1 channel", i));
    if (ims[i].width() != ims[0].width() || ims[i].height() != ims[0].height())
      throw Error(strf("sl decode: capture %zu: size differs from capture 0", i));
  }
}

}  // namespace

int PatternOptions::gray_bits() const {
  const int halves = int(std::ceil(2.0 * width / period));
  int b = 0;
  while ((1 << b) < halves) ++b;
  return b;
}

void PatternOptions::check() const {
  check_option(width > 0 && height > 0 && width <= 16384 && height <= 16384, "size", "must be 1..16384");
  check_option(steps >= 3 && steps <= 64, "steps", "must be 3..64");
  check_option(period >= 4 && period <= 2.0 * width, "period", "must be >= 4 px and at most twice the width");
  check_option(amplitude > 0 && offset - amplitude >= 0 && offset + amplitude <= 1, "amplitude",
               "offset +- amplitude must stay in [0, 1]");
}

void DecodeOptions::check() const {
  check_option(steps >= 3 && steps <= 64, "steps", "must be 3..64");
  check_option(period >= 4, "period", "must be >= 4 px");
  check_option(gray_bits >= 0 && gray_bits <= 16, "gray_bits", "must be 0..16");
  check_option(min_modulation >= 0, "min_modulation", "must be >= 0");
}

std::vector<ImageF> make_patterns(const PatternOptions& o) {
  o.check();
  std::vector<ImageF> out;
  for (int n = 0; n < o.steps; ++n) {
    ImageF im(o.width, o.height, 1);
    for (int x = 0; x < o.width; ++x) {
      const float v =
          float(o.offset + o.amplitude * std::cos(2 * M_PI * x / o.period + 2 * M_PI * n / o.steps));
      for (int y = 0; y < o.height; ++y) im.at(x, y) = v;
    }
    out.push_back(std::move(im));
  }
  const int bits = o.gray_bits();
  for (int b = 0; b < bits; ++b) {
    ImageF im(o.width, o.height, 1);
    for (int x = 0; x < o.width; ++x) {
      const unsigned h = unsigned(std::floor(2.0 * x / o.period));
      const float v = ((h ^ (h >> 1)) >> (bits - 1 - b)) & 1u ? 1.f : 0.f;
      for (int y = 0; y < o.height; ++y) im.at(x, y) = v;
    }
    out.push_back(std::move(im));
  }
  return out;
}

Decoded decode(const std::vector<ImageF>& cap, const DecodeOptions& o) {
  o.check();
  if (int(cap.size()) != o.steps + o.gray_bits)
    throw Error(strf("sl decode: expected %d captures (%d phase + %d Gray), got %zu", o.steps + o.gray_bits,
                     o.steps, o.gray_bits, cap.size()));
  check_same(cap);
  const int w = cap[0].width(), h = cap[0].height();
  Decoded d{ImageF(w, h, 1), ImageF(w, h, 1), ImageF(w, h, 1), ImageF(w, h, 1)};
  std::vector<double> cs(o.steps), sn(o.steps);
  for (int n = 0; n < o.steps; ++n)
    cs[n] = std::cos(2 * M_PI * n / o.steps), sn[n] = std::sin(2 * M_PI * n / o.steps);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      double C = 0, S = 0, A = 0;
      for (int n = 0; n < o.steps; ++n) {
        const double v = cap[n].at(x, y);
        C += v * cs[n], S += v * sn[n], A += v;
      }
      // I_n = A + B cos(phi + d_n): sum I cos d = N/2 B cos phi, sum I sin d = -N/2 B sin phi.
      double phi = std::atan2(-S, C);
      if (phi < 0) phi += 2 * M_PI;
      const double B = 2.0 / o.steps * std::hypot(C, S);
      A /= o.steps;
      d.wrapped.at(x, y) = float(phi);
      d.modulation.at(x, y) = float(B);
      d.offset.at(x, y) = float(A);
      if (B < o.min_modulation) {
        d.unwrapped.at(x, y) = kNaN;
        continue;
      }
      if (o.gray_bits == 0) {
        d.unwrapped.at(x, y) = float(phi);
        continue;
      }
      unsigned g = 0;
      for (int b = 0; b < o.gray_bits; ++b) g = (g << 1) | (cap[o.steps + b].at(x, y) > A ? 1u : 0u);
      unsigned half = g;
      for (unsigned s = g >> 1; s; s >>= 1) half ^= s;  // Gray -> binary
      // Centre of the half period the code names; the wrapped phase is within
      // a quarter period of it, so rounding absorbs a one-step code error.
      const double coarse = M_PI * (half + 0.5);
      d.unwrapped.at(x, y) = float(phi + 2 * M_PI * std::round((coarse - phi) / (2 * M_PI)));
    }
  return d;
}

double triangulate_column(const geometry::Vec3& ray, double col, const ProjectorCamera& rig) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const geometry::Vec3 rd = rig.R * ray;
  // Undistorted normalised projector x of the column.
  double a = (col - rig.projector.cx) / rig.projector.fx;
  if (!rig.projector_distortion.is_zero()) {
    // The ray's points t rd + T project to v + s w: v = rd.xy / rd.z (t ->
    // infinity), w = rd.z T.xy - T.z rd.xy. Find x on it with distorted x = xd.
    if (!(rd.z() > 0)) return nan;
    const geometry::Vec2 v(rd.x() / rd.z(), rd.y() / rd.z());
    const geometry::Vec2 w(rd.z() * rig.T.x() - rig.T.z() * rd.x(), rd.z() * rig.T.y() - rig.T.z() * rd.y());
    if (std::abs(w.x()) < 1e-12 * w.norm() || w.norm() == 0) return nan;  // epipolar line along the columns
    const double m = w.y() / w.x(), xd = a;
    auto g = [&](double x) {
      return rig.projector_distortion.distort({x, v.y() + (x - v.x()) * m}).x() - xd;
    };
    double x = xd;
    for (int it = 0; it < 20; ++it) {
      const double h = 1e-7, dg = (g(x + h) - g(x - h)) / (2 * h);
      if (!(std::abs(dg) > 1e-12)) return nan;
      const double step = g(x) / dg;
      x -= step;
      if (std::abs(step) < 1e-14) break;
    }
    if (!(std::abs(g(x)) < 1e-9)) return nan;  // no column point on this ray
    a = x;
  }
  // Plane of the column in projector coordinates: X_p - a Z_p = 0.
  const geometry::Vec3 n(1, 0, -a);
  const double den = n.dot(rd);
  if (std::abs(den) < 1e-12) return nan;
  const double t = -n.dot(rig.T) / den;
  return t > 0 ? t : nan;
}

ImageF depth_from_phase(const ImageF& unwrapped, double period, const ProjectorCamera& rig) {
  const int w = unwrapped.width(), h = unwrapped.height();
  ImageF depth(w, h, 1, kNaN);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float ph = unwrapped.at(x, y);
      if (!std::isfinite(ph)) continue;
      const geometry::Vec2 xn = rig.camera.unproject(geometry::Vec2(x, y));
      depth.at(x, y) = float(triangulate_column({xn.x(), xn.y(), 1}, phase_to_column(ph, period), rig));
    }
  return depth;
}

ImageF height_from_phase(const ImageF& obj, const ImageF& ref, const ReferencePlane& g) {
  if (obj.width() != ref.width() || obj.height() != ref.height())
    throw Error("sl height: object and reference phase maps differ in size");
  check_option(g.L > 0 && g.f0 > 0 && g.d != 0, "reference plane", "needs L > 0, f0 > 0, d != 0");
  ImageF out(obj.width(), obj.height(), 1, kNaN);
  for (int y = 0; y < obj.height(); ++y)
    for (int x = 0; x < obj.width(); ++x) {
      const double dphi = double(obj.at(x, y)) - ref.at(x, y);
      if (!std::isfinite(dphi)) continue;
      const double den = dphi - 2 * M_PI * g.f0 * g.d;
      if (std::abs(den) > 1e-12) out.at(x, y) = float(g.L * dphi / den);
    }
  return out;
}

}  // namespace px::active
