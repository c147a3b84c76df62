#include "learn/metrics.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>

#include "core/colormap.h"
#include "core/error.h"
#include "core/log.h"
#include "io/image_io.h"

namespace px::learn {
namespace {

void check_same(const ImageF& a, const ImageF& b, const char* what) {
  if (a.width() != b.width() || a.height() != b.height() || a.channels() != b.channels())
    throw Error(strf("%s: image sizes differ (%dx%dx%d vs %dx%dx%d)", what, a.width(), a.height(),
                     a.channels(), b.width(), b.height(), b.channels()));
}

// Separable 11-tap Gaussian, sigma 1.5, over the valid region of one channel.
std::vector<double> blur_valid(const std::vector<double>& x, int w, int h, int& ow, int& oh) {
  static const std::vector<double> g = [] {
    std::vector<double> k(11);
    double s = 0;
    for (int i = 0; i < 11; ++i) s += k[i] = std::exp(-(i - 5) * (i - 5) / (2 * 1.5 * 1.5));
    for (auto& v : k) v /= s;
    return k;
  }();
  ow = w - 10;
  oh = h - 10;
  std::vector<double> tmp(size_t(ow) * h), out(size_t(ow) * oh);
  for (int y = 0; y < h; ++y)
    for (int x0 = 0; x0 < ow; ++x0) {
      double s = 0;
      for (int k = 0; k < 11; ++k) s += g[k] * x[size_t(y) * w + x0 + k];
      tmp[size_t(y) * ow + x0] = s;
    }
  for (int y0 = 0; y0 < oh; ++y0)
    for (int x = 0; x < ow; ++x) {
      double s = 0;
      for (int k = 0; k < 11; ++k) s += g[k] * tmp[size_t(y0 + k) * ow + x];
      out[size_t(y0) * ow + x] = s;
    }
  return out;
}

}  // namespace

double psnr(const ImageF& a, const ImageF& b) {
  check_same(a, b, "psnr");
  double se = 0;
  size_t n = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int i = 0; i < a.width() * a.channels(); ++i, ++n) {
      double d = double(a.row(y)[i]) - b.row(y)[i];
      se += d * d;
    }
  if (n == 0) throw Error("psnr: empty images");
  double mse = se / n;
  return mse == 0 ? std::numeric_limits<double>::infinity() : 10 * std::log10(1.0 / mse);
}

double ssim(const ImageF& a, const ImageF& b) {
  check_same(a, b, "ssim");
  const int w = a.width(), h = a.height();
  if (w < 11 || h < 11) throw Error("ssim: images must be at least 11x11");
  const double c1 = 0.01 * 0.01, c2 = 0.03 * 0.03;
  double total = 0;
  for (int c = 0; c < a.channels(); ++c) {
    std::vector<double> x(size_t(w) * h), y(x.size()), xx(x.size()), yy(x.size()), xy(x.size());
    for (int r = 0; r < h; ++r)
      for (int q = 0; q < w; ++q) {
        size_t i = size_t(r) * w + q;
        x[i] = a.at(q, r, c);
        y[i] = b.at(q, r, c);
        xx[i] = x[i] * x[i];
        yy[i] = y[i] * y[i];
        xy[i] = x[i] * y[i];
      }
    int ow, oh;
    auto mx = blur_valid(x, w, h, ow, oh), my = blur_valid(y, w, h, ow, oh);
    auto sxx = blur_valid(xx, w, h, ow, oh), syy = blur_valid(yy, w, h, ow, oh),
         sxy = blur_valid(xy, w, h, ow, oh);
    double sum = 0;
    for (size_t i = 0; i < mx.size(); ++i) {
      double vx = sxx[i] - mx[i] * mx[i], vy = syy[i] - my[i] * my[i], cxy = sxy[i] - mx[i] * my[i];
      sum += ((2 * mx[i] * my[i] + c1) * (2 * cxy + c2)) /
             ((mx[i] * mx[i] + my[i] * my[i] + c1) * (vx + vy + c2));
    }
    total += sum / mx.size();
  }
  return total / a.channels();
}

ImageF to_rgb(const ImageF& im, float bg) {
  ImageF out(im.width(), im.height(), 3);
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x) {
      const int c = im.channels();
      float alpha = (c == 4 || c == 2) ? im.at(x, y, c - 1) : 1.f;
      for (int k = 0; k < 3; ++k) {
        float v = im.at(x, y, c >= 3 ? k : 0);
        out.at(x, y, k) = v * alpha + bg * (1.f - alpha);
      }
    }
  return out;
}

ImageF abs_error(const ImageF& a, const ImageF& b) {
  check_same(a, b, "abs_error");
  ImageF e(a.width(), a.height(), 1, 0.f);
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      float s = 0;
      for (int c = 0; c < a.channels(); ++c) s += std::abs(a.at(x, y, c) - b.at(x, y, c));
      e.at(x, y) = s / float(a.channels());
    }
  return e;
}

std::vector<ImageScore> eval_image_dirs(const std::string& pred_dir, const std::string& gt_dir, float bg,
                                        const std::string& error_dir, float* used) {
  namespace fs = std::filesystem;
  for (const auto& d : {pred_dir, gt_dir})
    if (!fs::is_directory(d)) throw Error(d + ": not a folder");
  std::vector<fs::path> preds;
  for (auto& e : fs::directory_iterator(pred_dir)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), ::tolower);
    if (e.is_regular_file() && (ext == ".png" || ext == ".jpg" || ext == ".exr")) preds.push_back(e.path());
  }
  std::sort(preds.begin(), preds.end());
  if (preds.empty()) throw Error(pred_dir + ": no PNG, JPG or EXR images");
  std::vector<fs::path> gts;
  for (const auto& p : preds) {
    fs::path g = fs::path(gt_dir) / p.filename();
    if (!fs::exists(g)) {
      // Same stem with another extension (renders as PNG, ground truth as PNG/JPG/EXR).
      for (const char* ext : {".png", ".jpg", ".exr"})
        if (fs::exists(fs::path(gt_dir) / (p.stem().string() + ext)))
          g = fs::path(gt_dir) / (p.stem().string() + ext);
    }
    if (!fs::exists(g))
      throw Error(p.string() + ": no ground-truth image named " + p.stem().string() + " in " + gt_dir);
    gts.push_back(g);
  }
  // The background the predictions were rendered over shows where the ground truth is transparent;
  // the first pair with such pixels decides.
  double bg_sum = 0;
  size_t bg_n = 0;
  for (size_t i = 0; i < preds.size() && bg_n == 0; ++i) {
    if (bg >= 0 && !used) break;
    const ImageF a = io::read_image_f(preds[i].string()), b = io::read_image_f(gts[i].string());
    const int ca = a.channels(), cb = b.channels();
    if (cb != 2 && cb != 4) break;  // opaque ground truth: the background does not matter
    if (a.width() != b.width() || a.height() != b.height()) continue;
    for (int y = 0; y < b.height(); ++y)
      for (int x = 0; x < b.width(); ++x)
        if (b.at(x, y, cb - 1) < 0.5f)
          for (int k = 0; k < 3; ++k, ++bg_n) bg_sum += a.at(x, y, ca >= 3 ? k : 0);
  }
  if (bg < 0) bg = bg_n && bg_sum / double(bg_n) > 0.5 ? 1.f : 0.f;
  if (used) *used = bg_n ? bg : -1.f;
  std::vector<ImageScore> out;
  std::vector<std::pair<std::string, ImageU8>> maps;  // written once every pair has scored
  for (size_t i = 0; i < preds.size(); ++i) {
    const fs::path &p = preds[i], &g = gts[i];
    ImageF a = to_rgb(io::read_image_f(p.string()), bg), b = to_rgb(io::read_image_f(g.string()), bg);
    if (a.width() != b.width() || a.height() != b.height())
      throw Error(strf("%s: size %dx%d differs from ground truth %s (%dx%d)", p.c_str(), a.width(),
                       a.height(), g.c_str(), b.width(), b.height()));
    out.push_back({p.filename().string(), psnr(a, b), ssim(a, b)});
    if (!error_dir.empty())
      maps.emplace_back(p.stem().string() + "_error.png", colorize(abs_error(a, b), 0.f, kErrorMapMax));
  }
  if (!error_dir.empty()) {
    fs::create_directories(error_dir);
    for (const auto& [name, im] : maps) io::write_png((fs::path(error_dir) / name).string(), im);
  }
  return out;
}

}  // namespace px::learn
