#include "sfm/sift_reference.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace px::sfm::sift {

namespace {

constexpr double kTwoPi = 6.2831853071795864;

float dog(const std::vector<ImageF>& g, int s, int x, int y) { return g[s + 2].at(x, y) - g[s + 1].at(x, y); }

// VLFeat's gradient of a Gaussian level: (modulus, angle in [0, 2 pi)); one-sided at the borders.
std::array<float, 2> gradient(const ImageF& g, int x, int y) {
  const int w = g.width(), h = g.height();
  const int xm = std::max(x - 1, 0), xp = std::min(x + 1, w - 1), ym = std::max(y - 1, 0),
            yp = std::min(y + 1, h - 1);
  float gx = g.at(xp, y) - g.at(xm, y), gy = g.at(x, yp) - g.at(x, ym);
  if (xp - xm == 2) gx *= 0.5f;
  if (yp - ym == 2) gy *= 0.5f;
  float a = std::atan2(gy, gx) + float(kTwoPi);
  if (a >= float(kTwoPi)) a -= float(kTwoPi);
  return {std::sqrt(gx * gx + gy * gy), a};
}

// One pass of the separable blur, along x (dir 0) or y (dir 1).
ImageF blur_pass(const ImageF& im, const std::vector<float>& taps, int dir) {
  const int w = im.width(), h = im.height(), W = int(taps.size()) - 1, n = dir == 0 ? w : h;
  ImageF out(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const int i = dir == 0 ? x : y;
      float acc = 0;
      for (int j = 0; j <= 2 * W; ++j) {
        const int k = std::clamp(i - W + j, 0, n - 1);
        acc += taps[std::abs(j - W)] * (dir == 0 ? im.at(k, y) : im.at(x, k));
      }
      out.at(x, y) = acc;
    }
  return out;
}

// Resampling weights of a triangle filter widened by 1 / scale (scale < 1).
std::vector<std::vector<std::pair<int, float>>> triangle_weights(int n_in, int n_out) {
  const double scale = double(n_out) / n_in, r = 1.0 / scale;
  std::vector<std::vector<std::pair<int, float>>> wts(n_out);
  for (int i = 0; i < n_out; ++i) {
    const double c = (i + 0.5) / scale - 0.5;
    double sum = 0;
    for (int j = int(std::floor(c - r)); j <= int(std::ceil(c + r)); ++j) {
      const double t = 1.0 - std::abs(j - c) / r;
      if (t <= 0) continue;
      wts[i].push_back({std::clamp(j, 0, n_in - 1), float(t)});
      sum += t;
    }
    for (auto& [j, t] : wts[i]) t = float(t / sum);
  }
  return wts;
}

}  // namespace

std::vector<float> gaussian_taps(double sigma) {
  const int W = std::max(int(std::ceil(4.0 * sigma)), 1);
  std::vector<float> full(2 * W + 1);
  float acc = 0;
  for (int j = 0; j <= 2 * W; ++j) {
    const float d = float(j - W) / float(sigma);
    full[j] = float(std::exp(-0.5 * double(d * d)));
    acc += full[j];
  }
  std::vector<float> taps(W + 1);
  for (int j = 0; j <= W; ++j) taps[j] = full[W + j] / acc;
  return taps;
}

Plan make_plan(int width, int height, const SiftOptions& opt) {
  Plan p;
  const int S = p.levels = opt.octave_resolution;
  p.first_octave = opt.first_octave;
  const double k = std::pow(2.0, 1.0 / S);
  p.sigma0 = 1.6 * k;
  for (int i = 0; i < opt.num_octaves; ++i) {
    const int o = opt.first_octave + i;
    const int w = o < 0 ? width << -o : width >> o, h = o < 0 ? height << -o : height >> o;
    if (w < 3 || h < 3) break;
    p.octaves.push_back({o, w, h});
  }
  // Level -1 has sigma 1.6; the image is assumed blurred by 0.5 input pixels
  // (1 pixel of the upsampled octave: less than 1.6 for first_octave >= -1).
  const double sa = 1.6, sb = 0.5 * std::pow(2.0, -opt.first_octave);
  p.taps.push_back(gaussian_taps(std::sqrt(sa * sa - sb * sb)));
  const double dsigma0 = p.sigma0 * std::sqrt(1.0 - 1.0 / (k * k));
  for (int s = 0; s <= S + 1; ++s) p.taps.push_back(gaussian_taps(dsigma0 * std::pow(k, s)));
  p.extrema_threshold = float(0.8 * opt.peak_threshold);
  return p;
}

ImageF limit_size(const ImageF& gray, int max_size, std::array<double, 2>& scale) {
  scale = {1.0, 1.0};
  const int w = gray.width(), h = gray.height();
  if (std::max(w, h) <= max_size) return gray;
  const double f = double(max_size) / std::max(w, h);
  const int nw = std::max(1, int(w * f)), nh = std::max(1, int(h * f));
  const auto wx = triangle_weights(w, nw), wy = triangle_weights(h, nh);
  ImageF rows(nw, h, 1), out(nw, nh, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < nw; ++x) {
      float acc = 0;
      for (const auto& [j, t] : wx[x]) acc += t * gray.at(j, y);
      rows.at(x, y) = acc;
    }
  for (int y = 0; y < nh; ++y)
    for (int x = 0; x < nw; ++x) {
      float acc = 0;
      for (const auto& [j, t] : wy[y]) acc += t * rows.at(x, j);
      out.at(x, y) = acc;
    }
  scale = {double(w) / nw, double(h) / nh};
  return out;
}

ImageF upsample2(const ImageF& im) {
  const int w = im.width(), h = im.height();
  // Rows first, then columns, each as VLFeat's copy_and_upsample_rows.
  auto up_row = [&](int x, int y) {
    const int X = x >> 1;
    return (x & 1) == 0 || X + 1 >= w ? im.at(X, y) : 0.5f * (im.at(X, y) + im.at(X + 1, y));
  };
  ImageF out(2 * w, 2 * h, 1);
  for (int y = 0; y < 2 * h; ++y)
    for (int x = 0; x < 2 * w; ++x) {
      const int Y = y >> 1;
      out.at(x, y) = (y & 1) == 0 || Y + 1 >= h ? up_row(x, Y) : 0.5f * (up_row(x, Y) + up_row(x, Y + 1));
    }
  return out;
}

ImageF downsample2(const ImageF& im) {
  ImageF out(im.width() / 2, im.height() / 2, 1);
  for (int y = 0; y < out.height(); ++y)
    for (int x = 0; x < out.width(); ++x) out.at(x, y) = im.at(2 * x, 2 * y);
  return out;
}

ImageF blur(const ImageF& im, const std::vector<float>& taps) {
  return blur_pass(blur_pass(im, taps, 0), taps, 1);
}

ImageF first_level(const ImageF& gray, const Plan& plan) {
  return blur(plan.first_octave < 0 ? upsample2(gray) : gray, plan.taps[0]);
}

std::vector<ImageF> octave_levels(ImageF level_m1, const Plan& plan) {
  std::vector<ImageF> g;
  g.push_back(std::move(level_m1));
  for (int s = 0; s <= plan.levels + 1; ++s) g.push_back(blur(g.back(), plan.taps[1 + s]));
  return g;
}

std::vector<Candidate> find_extrema(const std::vector<ImageF>& g, float threshold) {
  std::vector<Candidate> out;
  const int w = g[0].width(), h = g[0].height(), S = int(g.size()) - 3;
  for (int s = 0; s < S; ++s)
    for (int y = 1; y < h - 1; ++y)
      for (int x = 1; x < w - 1; ++x) {
        const float v = dog(g, s, x, y);
        bool is_max = v >= threshold, is_min = v <= -threshold;
        if (!is_max && !is_min) continue;
        for (int ds = -1; ds <= 1; ++ds)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dx = -1; dx <= 1; ++dx) {
              if (ds == 0 && dy == 0 && dx == 0) continue;
              const float u = dog(g, s + ds, x + dx, y + dy);
              is_max = is_max && v > u;
              is_min = is_min && v < u;
            }
        if (is_max || is_min) out.push_back({x, y, s});
      }
  return out;
}

Refined refine(const std::vector<ImageF>& g, const Candidate& c, const Plan& plan, const SiftOptions& opt) {
  const int w = g[0].width(), h = g[0].height(), S = plan.levels, s = c.s;
  int x = c.x, y = c.y, dx = 0, dy = 0;
  double b[3] = {0, 0, 0}, Dx = 0, Dy = 0, Ds = 0, Dxx = 0, Dyy = 0, Dxy = 0, v0 = 0;
  for (int iter = 0; iter < 5; ++iter) {
    x += dx;
    y += dy;
    auto D = [&](int u, int v, int t) { return double(dog(g, s + t, x + u, y + v)); };
    v0 = D(0, 0, 0);
    Dx = 0.5 * (D(1, 0, 0) - D(-1, 0, 0));
    Dy = 0.5 * (D(0, 1, 0) - D(0, -1, 0));
    Ds = 0.5 * (D(0, 0, 1) - D(0, 0, -1));
    Dxx = D(1, 0, 0) + D(-1, 0, 0) - 2.0 * v0;
    Dyy = D(0, 1, 0) + D(0, -1, 0) - 2.0 * v0;
    const double Dss = D(0, 0, 1) + D(0, 0, -1) - 2.0 * v0;
    Dxy = 0.25 * (D(1, 1, 0) + D(-1, -1, 0) - D(-1, 1, 0) - D(1, -1, 0));
    const double Dxs = 0.25 * (D(1, 0, 1) + D(-1, 0, -1) - D(-1, 0, 1) - D(1, 0, -1));
    const double Dys = 0.25 * (D(0, 1, 1) + D(0, -1, -1) - D(0, -1, 1) - D(0, 1, -1));
    double A[3][3] = {{Dxx, Dxy, Dxs}, {Dxy, Dyy, Dys}, {Dxs, Dys, Dss}};
    b[0] = -Dx, b[1] = -Dy, b[2] = -Ds;
    for (int j = 0; j < 3; ++j) {
      double maxa = 0, maxabsa = 0;
      int maxi = -1;
      for (int r = j; r < 3; ++r)
        if (std::abs(A[r][j]) > maxabsa) maxa = A[r][j], maxabsa = std::abs(A[r][j]), maxi = r;
      if (maxabsa < 1e-10) {
        b[0] = b[1] = b[2] = 0;
        break;
      }
      for (int jj = j; jj < 3; ++jj) {
        const double t = A[maxi][jj];
        A[maxi][jj] = A[j][jj];
        A[j][jj] = t / maxa;
      }
      std::swap(b[j], b[maxi]);
      b[j] /= maxa;
      for (int r = j + 1; r < 3; ++r) {
        const double f = A[r][j];
        for (int jj = j; jj < 3; ++jj) A[r][jj] -= f * A[j][jj];
        b[r] -= f * b[j];
      }
    }
    for (int r = 2; r > 0; --r)
      for (int rr = r - 1; rr >= 0; --rr) b[rr] -= b[r] * A[rr][r];
    dx = (b[0] > 0.6 && x < w - 2 ? 1 : 0) + (b[0] < -0.6 && x > 1 ? -1 : 0);
    dy = (b[1] > 0.6 && y < h - 2 ? 1 : 0) + (b[1] < -0.6 && y > 1 ? -1 : 0);
    if (dx == 0 && dy == 0) break;
  }
  const double val = v0 + 0.5 * (Dx * b[0] + Dy * b[1] + Ds * b[2]);
  const double score = (Dxx + Dyy) * (Dxx + Dyy) / (Dxx * Dyy - Dxy * Dxy);
  const double xn = x + b[0], yn = y + b[1], sn = s + b[2], te = opt.edge_threshold;
  Refined k;
  k.x = float(xn), k.y = float(yn), k.s = float(sn), k.sigma = float(plan.sigma0 * std::pow(2.0, sn / S));
  k.level = s, k.ix = x, k.iy = y;
  k.valid = std::abs(val) > opt.peak_threshold && score < (te + 1) * (te + 1) / te && score >= 0 &&
            std::abs(b[0]) < 1.5 && std::abs(b[1]) < 1.5 && std::abs(b[2]) < 1.5 && xn >= 0 && xn <= w - 1 &&
            yn >= 0 && yn <= h - 1 && sn >= -1 && sn <= S + 1;
  return k;
}

std::vector<float> orientations(const std::vector<ImageF>& gauss, const Refined& k, int max_ori) {
  constexpr int NB = 36;
  const ImageF& g = gauss[k.level + 1];
  const int w = g.width(), h = g.height(), xi = int(k.x + 0.5f), yi = int(k.y + 0.5f);
  const double sigmaw = 1.5 * k.sigma;
  const int W = std::max(int(std::floor(3.0 * sigmaw)), 1);
  double hist[NB] = {};
  for (int ys = std::max(-W, -yi); ys <= std::min(W, h - 1 - yi); ++ys)
    for (int xs = std::max(-W, -xi); xs <= std::min(W, w - 1 - xi); ++xs) {
      const double dx = double(xi + xs) - k.x, dy = double(yi + ys) - k.y, r2 = dx * dx + dy * dy;
      if (r2 >= W * W + 0.6) continue;
      const double wgt = std::exp(-r2 / (2 * sigmaw * sigmaw));
      const auto [mod, ang] = gradient(g, xi + xs, yi + ys);
      const double fbin = NB * ang / kTwoPi;
      const int bin = int(std::floor(fbin - 0.5));
      const double rbin = fbin - bin - 0.5;
      hist[(bin + NB) % NB] += (1 - rbin) * mod * wgt;
      hist[(bin + 1) % NB] += rbin * mod * wgt;
    }
  for (int it = 0; it < 6; ++it) {
    double prev = hist[NB - 1];
    const double first = hist[0];
    for (int b = 0; b < NB - 1; ++b) {
      const double nh = (prev + hist[b] + hist[b + 1]) / 3.0;
      prev = hist[b];
      hist[b] = nh;
    }
    hist[NB - 1] = (prev + hist[NB - 1] + first) / 3.0;
  }
  const double maxh = *std::max_element(hist, hist + NB);
  std::vector<std::pair<double, float>> peaks;  // (height, angle)
  for (int b = 0; b < NB; ++b) {
    const double h0 = hist[b], hm = hist[(b + NB - 1) % NB], hp = hist[(b + 1) % NB];
    if (!(h0 > 0.8 * maxh && h0 > hm && h0 > hp)) continue;
    const double di = -0.5 * (hp - hm) / (hp + hm - 2 * h0);
    double th = kTwoPi * (b + di + 0.5) / NB;
    if (th >= kTwoPi) th -= kTwoPi;
    if (th < 0) th += kTwoPi;
    peaks.push_back({h0, float(th)});
  }
  std::stable_sort(peaks.begin(), peaks.end(),
                   [](const auto& a, const auto& b) { return a.first > b.first; });
  std::vector<float> out;
  for (size_t j = 0; j < peaks.size() && int(j) < max_ori; ++j) out.push_back(peaks[j].second);
  return out;
}

std::array<float, 128> raw_descriptor(const std::vector<ImageF>& gauss, const Refined& k, float angle0) {
  constexpr int NBP = 4, NBO = 8;
  const ImageF& g = gauss[k.level + 1];
  const int w = g.width(), h = g.height(), xi = int(k.x + 0.5f), yi = int(k.y + 0.5f);
  const float st0 = std::sin(angle0), ct0 = std::cos(angle0), SBP = 3.0f * k.sigma;
  const int W = int(std::floor(std::sqrt(2.0) * SBP * (NBP + 1) / 2.0 + 0.5));
  std::array<float, 128> d{};
  for (int dyi = std::max(-W, 1 - yi); dyi <= std::min(W, h - 2 - yi); ++dyi)
    for (int dxi = std::max(-W, 1 - xi); dxi <= std::min(W, w - 2 - xi); ++dxi) {
      const auto [mod, ang] = gradient(g, xi + dxi, yi + dyi);
      float theta = ang - angle0;
      if (theta < 0) theta += float(kTwoPi);
      const float dx = float(xi + dxi) - k.x, dy = float(yi + dyi) - k.y;
      const float nx = (ct0 * dx + st0 * dy) / SBP, ny = (-st0 * dx + ct0 * dy) / SBP;
      const float nt = NBO * theta / float(kTwoPi);
      const float win = std::exp(-(nx * nx + ny * ny) / 8.0f);
      const int binx = int(std::floor(nx - 0.5f)), biny = int(std::floor(ny - 0.5f)),
                bint = int(std::floor(nt));
      const float rbinx = nx - (binx + 0.5f), rbiny = ny - (biny + 0.5f), rbint = nt - bint;
      for (int ux = 0; ux < 2; ++ux)
        for (int uy = 0; uy < 2; ++uy) {
          const int bx = binx + ux, by = biny + uy;
          if (bx < -NBP / 2 || bx >= NBP / 2 || by < -NBP / 2 || by >= NBP / 2) continue;
          const float wxy = win * mod * std::abs(1 - ux - rbinx) * std::abs(1 - uy - rbiny);
          const int cell = (by + NBP / 2) * NBP * NBO + (bx + NBP / 2) * NBO;
          d[cell + bint % NBO] += wxy * std::abs(1 - rbint);
          d[cell + (bint + 1) % NBO] += wxy * std::abs(rbint);
        }
    }
  auto normalise = [&] {
    float n2 = 0;
    for (float v : d) n2 += v * v;
    const float n = std::sqrt(n2) + 1.19209290e-07f;
    for (float& v : d) v /= n;
  };
  normalise();
  for (float& v : d) v = std::min(v, 0.2f);
  normalise();
  return d;
}

std::array<uint8_t, 128> finish_descriptor(const std::array<float, 128>& raw, SiftOptions::Normalization n) {
  std::array<float, 128> d = raw;
  if (n == SiftOptions::Normalization::l1_root) {
    float l1 = 0;
    for (float v : d) l1 += v;
    for (float& v : d) v = l1 > 0 ? std::sqrt(v / l1) : 0.f;
  }
  std::array<uint8_t, 128> out{};
  for (int f = 0; f < 128; ++f) {
    const int src = (f & ~7) | ((8 - (f & 7)) & 7);  // COLMAP's VLFeat-to-UBC orientation order
    out[f] = uint8_t(std::min(255.f, std::floor(512.f * d[src] + 0.5f)));
  }
  return out;
}

uint64_t detection_key(int octave_index, const Candidate& c, int orientation_index) {
  return ((((uint64_t(octave_index) * 32 + uint64_t(c.s)) * 65536 + uint64_t(c.y)) * 65536 + uint64_t(c.x)) *
          4) +
         uint64_t(orientation_index);
}

Keypoint to_image(const Refined& k, float angle, int octave, const std::array<double, 2>& scale) {
  const double f = std::ldexp(1.0, octave);
  return {float((k.x * f + 0.5) * scale[0]), float((k.y * f + 0.5) * scale[1]),
          float(k.sigma * f * 0.5 * (scale[0] + scale[1])), angle};
}

FeatureSet select_features(std::vector<Detection> d, int max_num_features) {
  std::sort(d.begin(), d.end(), [](const Detection& a, const Detection& b) { return a.key < b.key; });
  if (d.size() > size_t(max_num_features)) {
    std::stable_sort(d.begin(), d.end(),
                     [](const Detection& a, const Detection& b) { return a.kp.scale > b.kp.scale; });
    d.resize(max_num_features);
    std::sort(d.begin(), d.end(), [](const Detection& a, const Detection& b) { return a.key < b.key; });
  }
  FeatureSet fs;
  fs.keypoints.reserve(d.size());
  fs.descriptors.reserve(d.size() * 128);
  for (const Detection& x : d) {
    fs.keypoints.push_back(x.kp);
    fs.descriptors.insert(fs.descriptors.end(), x.desc.begin(), x.desc.end());
  }
  return fs;
}

FeatureSet extract_cpu(const ImageF& gray, const SiftOptions& opt) {
  opt.check();
  std::array<double, 2> scale;
  const ImageF im = limit_size(gray, opt.max_image_size, scale);
  const Plan plan = make_plan(im.width(), im.height(), opt);
  std::vector<Detection> found;
  if (plan.octaves.empty()) return {};
  ImageF base = first_level(im, plan);
  for (size_t i = 0; i < plan.octaves.size(); ++i) {
    const std::vector<ImageF> g = octave_levels(std::move(base), plan);
    for (const Candidate& c : find_extrema(g, plan.extrema_threshold)) {
      const Refined k = refine(g, c, plan, opt);
      if (!k.valid) continue;
      const std::vector<float> angles =
          opt.upright ? std::vector<float>{0.f} : orientations(g, k, opt.max_num_orientations);
      for (size_t j = 0; j < angles.size(); ++j)
        found.push_back({detection_key(int(i), c, int(j)), to_image(k, angles[j], plan.octaves[i].o, scale),
                         finish_descriptor(raw_descriptor(g, k, angles[j]), opt.normalization)});
    }
    base = downsample2(g[plan.levels]);
  }
  return select_features(std::move(found), opt.max_num_features);
}

}  // namespace px::sfm::sift
