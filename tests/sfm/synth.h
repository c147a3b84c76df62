#pragma once
// Synthetic test images for SIFT and matching: random Gaussian blobs (bright
// and dark, radii 1.5-8 units) over grey, plus optional noise, rendered at
// `scale` pixels per unit so one pattern can be drawn at several sizes.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "core/image.h"

namespace px::test {

struct Blob {
  double x, y, r, a;
};

inline std::vector<Blob> random_blobs(double w, double h, int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, w), uy(0, h), ur(1.5, 8), ua(0.15, 0.45), sign(0, 1);
  std::vector<Blob> b(n);
  for (Blob& x : b) x = {ux(rng), uy(rng), ur(rng), sign(rng) < 0.5 ? -ua(rng) : ua(rng)};
  return b;
}

// w x h pixels showing the pattern's [0, w / scale] x [0, h / scale]; noise: uniform amplitude.
inline ImageF render_blobs(const std::vector<Blob>& blobs, int w, int h, double scale, double noise = 0,
                           unsigned seed = 7) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> un(-noise, noise);
  ImageF im(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double u = (x + 0.5) / scale, v = (y + 0.5) / scale;
      double f = 0.5;
      for (const Blob& b : blobs) {
        const double d2 = (u - b.x) * (u - b.x) + (v - b.y) * (v - b.y);
        if (d2 < 25 * b.r * b.r) f += b.a * std::exp(-d2 / (2 * b.r * b.r));
      }
      im.at(x, y) = float(std::clamp(f + (noise > 0 ? un(rng) : 0.0), 0.0, 1.0));
    }
  return im;
}

// Uniform noise in blocks of b x b pixels: dense texture, many extrema.
inline ImageF block_noise(int w, int h, int b, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  const int bw = (w + b - 1) / b;
  std::vector<float> cells(size_t(bw) * ((h + b - 1) / b));
  for (float& c : cells) c = u(rng);
  ImageF im(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) im.at(x, y) = cells[size_t(y / b) * bw + x / b];
  return im;
}

// Rotated by 90 degrees clockwise on screen: pixel (x, y) goes to (h - 1 - y, x).
inline ImageF rotate90(const ImageF& im) {
  ImageF out(im.height(), im.width(), 1);
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x) out.at(im.height() - 1 - y, x) = im.at(x, y);
  return out;
}

}  // namespace px::test
