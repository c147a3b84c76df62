#include "active/tof.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <vector>

#include "core/error.h"
#include "core/log.h"

namespace px::active {
namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
}

ToFFrame demodulate4(const std::vector<ImageF>& q, double f) {
  if (q.size() != 4)
    throw Error(strf("tof decode: expected 4 phase images (0/90/180/270), got %zu", q.size()));
  check_option(f > 0, "freq", "must be positive");
  for (size_t i = 0; i < 4; ++i)
    if (q[i].channels() != 1 || q[i].width() != q[0].width() || q[i].height() != q[0].height())
      throw Error(strf("tof decode: image %zu: expected 1 channel and the size of image 0", i));
  const int w = q[0].width(), h = q[0].height();
  ToFFrame out{ImageF(w, h, 1), ImageF(w, h, 1), ImageF(w, h, 1), ImageF(w, h, 1)};
  const double scale = kLightSpeed / (4 * M_PI * f);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double i = double(q[0].at(x, y)) - q[2].at(x, y), s = double(q[1].at(x, y)) - q[3].at(x, y);
      double phi = std::atan2(s, i);
      if (phi < 0) phi += 2 * M_PI;
      out.phase.at(x, y) = float(phi);
      out.amplitude.at(x, y) = float(0.5 * std::hypot(i, s));
      out.offset.at(x, y) = 0.25f * (q[0].at(x, y) + q[1].at(x, y) + q[2].at(x, y) + q[3].at(x, y));
      out.depth.at(x, y) = float(phi * scale);
    }
  return out;
}

void DualFreqOptions::check() const {
  check_option(f1 > 0 && f2 > 0 && f1 != f2, "f1/f2", "two different positive frequencies");
  check_option(max_range >= 0, "max_range", "must be >= 0");
}

double DualFreqOptions::range() const {
  if (max_range > 0) return max_range;
  const long g = std::gcd(std::lround(f1 / 1e3), std::lround(f2 / 1e3));
  return unambiguous_range(g * 1e3);
}

ImageF unwrap_dual(const ImageF& d1, const ImageF& d2, const DualFreqOptions& o) {
  o.check();
  if (d1.width() != d2.width() || d1.height() != d2.height())
    throw Error("tof unwrap: depth maps differ in size");
  const double r1 = unambiguous_range(o.f1), r2 = unambiguous_range(o.f2);
  const double range = o.range();
  const int n1max = int(std::ceil(range / r1));
  ImageF out(d1.width(), d1.height(), 1, kNaN);
  for (int y = 0; y < d1.height(); ++y)
    for (int x = 0; x < d1.width(); ++x) {
      const double a = d1.at(x, y), b = d2.at(x, y);
      if (!std::isfinite(a) || !std::isfinite(b)) continue;
      double best = 1e300, depth = kNaN;
      for (int n1 = 0; n1 < n1max; ++n1) {
        const double za = a + n1 * r1;
        if (za >= range) break;
        const double n2 = std::max(0.0, std::round((za - b) / r2));
        const double zb = b + n2 * r2;
        const double e = std::abs(za - zb);
        if (e < best) {
          best = e;
          // Noise in each depth scales with its wavelength: weight by 1/r^2.
          depth = (za / (r1 * r1) + zb / (r2 * r2)) / (1 / (r1 * r1) + 1 / (r2 * r2));
        }
      }
      out.at(x, y) = float(depth);
    }
  return out;
}

void mask_low_amplitude(ImageF& depth, const ImageF& amp, float min_amplitude) {
  if (depth.width() != amp.width() || depth.height() != amp.height())
    throw Error("tof: depth and amplitude differ in size");
  for (int y = 0; y < depth.height(); ++y)
    for (int x = 0; x < depth.width(); ++x)
      if (!(amp.at(x, y) >= min_amplitude)) depth.at(x, y) = kNaN;
}

int filter_flying_pixels(ImageF& depth, float abs_m, float rel) {
  const ImageF src = depth;
  const int w = src.width(), h = src.height();
  const int ax[4][2] = {{1, 0}, {0, 1}, {1, 1}, {1, -1}};
  int removed = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float z = src.at(x, y);
      if (!std::isfinite(z)) continue;
      const float thr = std::max(abs_m, rel * z);
      for (const auto& a : ax) {
        const int x0 = x - a[0], y0 = y - a[1], x1 = x + a[0], y1 = y + a[1];
        if (x0 < 0 || x1 >= w || y0 < 0 || y0 >= h || y1 < 0 || y1 >= h) continue;
        // NaN neighbours compare false and so never flag a pixel.
        if (std::abs(src.at(x0, y0) - z) > thr && std::abs(src.at(x1, y1) - z) > thr) {
          depth.at(x, y) = kNaN;
          ++removed;
          break;
        }
      }
    }
  return removed;
}

void ToFDepthOptions::check() const {
  check_option(f1 > 0, "freq", "must be positive");
  check_option(f2 >= 0 && f2 != f1, "freq2", "must be positive and differ from freq (or 0: one frequency)");
  check_option(max_range >= 0, "max_range", "must be >= 0");
  check_option(min_amplitude >= 0, "min_amplitude", "must be >= 0");
  check_option(flying_abs >= 0 && flying_rel >= 0, "flying", "thresholds must be >= 0");
}

ToFDepth tof_depth(const std::vector<ImageF>& q1, const std::vector<ImageF>& q2, const ToFDepthOptions& o) {
  o.check();
  ToFDepth r{demodulate4(q1, o.f1), {}, 0};
  r.depth = r.first.depth;
  if (o.f2 > 0) r.depth = unwrap_dual(r.depth, demodulate4(q2, o.f2).depth, {o.f1, o.f2, o.max_range});
  if (o.min_amplitude > 0) mask_low_amplitude(r.depth, r.first.amplitude, o.min_amplitude);
  if (o.flying) r.flying_removed = filter_flying_pixels(r.depth, o.flying_abs, o.flying_rel);
  return r;
}

DToFResult dtof_depth(const Histogram& h, double min_signal) {
  check_option(h.bin_s > 0, "bin", "width must be positive");
  if (h.counts.size() < 5) throw Error("dtof: histogram needs at least 5 bins");
  DToFResult r;
  std::vector<double> sorted = h.counts;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  r.ambient = sorted[sorted.size() / 2];
  // Centroid over +-3 bins, re-centred until it settles: a noisy maximum bin
  // one off the true peak would otherwise bias a fixed window.
  double centre = double(std::max_element(h.counts.begin(), h.counts.end()) - h.counts.begin()) + 0.5;
  double w = 0;
  for (int it = 0; it < 4; ++it) {
    const long c0 = long(std::floor(centre));
    double m = 0;
    w = 0;
    for (long i = c0 - 3; i <= c0 + 3; ++i) {
      if (i < 0 || i >= long(h.counts.size())) continue;
      const double c = std::max(0.0, h.counts[i] - r.ambient);
      w += c, m += c * (i + 0.5);
    }
    if (w <= 0) break;
    centre = m / w;
  }
  r.signal = w;
  if (w < min_signal) {
    r.depth = r.time_s = std::numeric_limits<double>::quiet_NaN();
    return r;
  }
  r.time_s = h.t0_s + centre * h.bin_s;
  r.depth = kLightSpeed * r.time_s / 2;
  return r;
}

}  // namespace px::active
