#include "stereo/geometry.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"

namespace px::stereo {

namespace {
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
JsonCalibReader& json_reader() {
  static JsonCalibReader r;
  return r;
}
std::string trim(std::string s) {
  auto b = s.find_first_not_of(" \t\r\n"), e = s.find_last_not_of(" \t\r\n");
  return b == std::string::npos ? "" : s.substr(b, e - b + 1);
}
}  // namespace

std::array<double, 16> Calib::Q() const {
  // OpenCV stereoRectify's Q with Tx = -B and cx' = cx + doffs.
  return {1, 0, 0, -cx(), 0, 1, 0, -cy(), 0, 0, 0, f(), 0, 0, 1.0 / baseline, doffs / baseline};
}

Calib read_middlebury_calib(const std::string& path) {
  std::string text = read_text(path);
  Calib c;
  bool have[5] = {};
  std::istringstream in(text);
  std::string line;
  auto num = [&](const std::string& key, const std::string& v) {
    try {
      size_t used = 0;
      double d = std::stod(v, &used);
      if (trim(v.substr(used)).size()) throw std::invalid_argument("trailing");
      return d;
    } catch (const std::exception&) {
      fail(path, key + ": not a number: '" + v + "'");
    }
  };
  while (std::getline(in, line)) {
    line = trim(line);
    if (line.empty() || line[0] == '#') continue;
    auto eq = line.find('=');
    if (eq == std::string::npos) fail(path, "expected key=value, got '" + line + "'");
    std::string key = trim(line.substr(0, eq)), v = trim(line.substr(eq + 1));
    if (key == "cam0" || key == "cam1") {
      std::string s = v;
      if (s.size() < 2 || s.front() != '[' || s.back() != ']')
        fail(path, key + ": expected [a b c; d e f; g h i]");
      s = s.substr(1, s.size() - 2);
      std::replace(s.begin(), s.end(), ';', ' ');
      std::istringstream ms(s);
      auto& m = key == "cam0" ? c.cam0 : c.cam1;
      for (int i = 0; i < 9; ++i)
        if (!(ms >> m[i])) fail(path, key + ": expected 9 numbers");
      std::string extra;
      if (ms >> extra) fail(path, key + ": more than 9 numbers");
      have[key == "cam0" ? 0 : 1] = true;
    } else if (key == "doffs") {
      c.doffs = num(key, v);
      have[2] = true;
    } else if (key == "baseline") {
      c.baseline = num(key, v);
      have[3] = true;
    } else if (key == "width") {
      c.width = int(num(key, v));
    } else if (key == "height") {
      c.height = int(num(key, v));
    } else if (key == "ndisp") {
      c.ndisp = int(num(key, v));
    }
  }
  const char* names[] = {"cam0", "cam1", "doffs", "baseline"};
  for (int i = 0; i < 4; ++i)
    if (!have[i]) fail(path, std::string(names[i]) + ": missing");
  if (!(c.baseline > 0)) fail(path, "baseline: must be > 0");
  if (!(c.cam0[0] > 0)) fail(path, "cam0: focal length must be > 0");
  return c;
}

void set_json_calib_reader(JsonCalibReader reader) { json_reader() = std::move(reader); }

Calib read_calibration(const std::string& path) {
  if (path.size() >= 5 && path.substr(path.size() - 5) == ".json") {
    if (!json_reader())
      fail(path, "JSON calibration is not supported yet (the calibration module provides it)");
    return json_reader()(path);
  }
  return read_middlebury_calib(path);
}

ImageF disparity_to_depth(const ImageF& disp, double f, double baseline, double doffs) {
  ImageF z(disp.width(), disp.height(), 1);
  for (int y = 0; y < disp.height(); ++y)
    for (int x = 0; x < disp.width(); ++x) {
      double d = disp.at(x, y) + doffs, zz = f * baseline / d;
      z.at(x, y) = std::isfinite(zz) && zz > 0 ? float(zz) : kNaN;
    }
  return z;
}

ImageF reproject(const ImageF& disp, const std::array<double, 16>& Q) {
  ImageF out(disp.width(), disp.height(), 3);
  for (int y = 0; y < disp.height(); ++y)
    for (int x = 0; x < disp.width(); ++x) {
      double d = disp.at(x, y), v[4];
      for (int r = 0; r < 4; ++r) v[r] = Q[r * 4] * x + Q[r * 4 + 1] * y + Q[r * 4 + 2] * d + Q[r * 4 + 3];
      bool ok = !std::isnan(d) && v[3] > 0;
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = ok ? float(v[c] / v[3]) : kNaN;
    }
  return out;
}

size_t write_ply_points(const std::string& path, const ImageF& xyz, const ImageU8& colour) {
  if (xyz.channels() != 3) throw Error(path + ": xyz image must have 3 channels");
  bool has_c = !colour.empty();
  if (has_c && (colour.width() != xyz.width() || colour.height() != xyz.height()))
    throw Error(path + ": colour image size differs from the disparity");
  std::vector<char> body;
  size_t n = 0;
  for (int y = 0; y < xyz.height(); ++y)
    for (int x = 0; x < xyz.width(); ++x) {
      float p[3] = {xyz.at(x, y, 0), xyz.at(x, y, 1), xyz.at(x, y, 2)};
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) continue;
      uint8_t rgb[3] = {200, 200, 200};
      if (has_c)
        for (int c = 0; c < 3; ++c) rgb[c] = colour.at(x, y, colour.channels() >= 3 ? c : 0);
      size_t o = body.size();
      body.resize(o + 15);
      std::memcpy(&body[o], p, 12);
      std::memcpy(&body[o + 12], rgb, 3);
      ++n;
    }
  std::string header = strf(
      "ply\nformat binary_little_endian 1.0\ncomment parallax stereo\nelement vertex %zu\n"
      "property float x\nproperty float y\nproperty float z\n"
      "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
      n);
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(header.data(), header.size());
    f.write(body.data(), body.size());
    close_checked(f, path);
  });
  return n;
}

Eval evaluate(const ImageF& disp, const ImageF& gt, const ImageU8* mask) {
  if (disp.width() != gt.width() || disp.height() != gt.height())
    throw Error(strf("eval: disparity %dx%d and ground truth %dx%d differ in size", disp.width(),
                     disp.height(), gt.width(), gt.height()));
  if (mask && (mask->width() != gt.width() || mask->height() != gt.height()))
    throw Error("eval: mask size differs from the ground truth");
  const double th[4] = {0.5, 1, 2, 4};
  Eval e;
  size_t bad_all[4] = {}, bad_v[4] = {}, d1a = 0, d1v = 0, nv = 0, n = 0;
  double sa = 0, s2 = 0;
  for (int y = 0; y < gt.height(); ++y)
    for (int x = 0; x < gt.width(); ++x) {
      float g = gt.at(x, y);
      if (std::isnan(g) || g <= 0 || (mask && mask->at(x, y) == 0)) continue;
      ++n;
      float d = disp.at(x, y);
      if (!std::isfinite(d)) {
        for (auto& b : bad_all) ++b;
        ++d1a;
        continue;
      }
      ++nv;
      double err = std::fabs(d - g);
      for (int i = 0; i < 4; ++i)
        if (err > th[i]) {
          ++bad_all[i];
          ++bad_v[i];
        }
      if (err > 3 && err > 0.05 * g) {
        ++d1a;
        ++d1v;
      }
      sa += err;
      s2 += err * err;
    }
  e.all.n = n;
  e.valid.n = nv;
  for (int i = 0; i < 4; ++i) {
    e.all.bad[i] = n ? double(bad_all[i]) / n : 0;
    e.valid.bad[i] = nv ? double(bad_v[i]) / nv : 0;
  }
  e.all.invalid = n ? double(n - nv) / n : 0;
  e.all.d1 = n ? double(d1a) / n : 0;
  e.valid.d1 = nv ? double(d1v) / nv : 0;
  e.all.avgerr = e.valid.avgerr = nv ? sa / nv : 0;
  e.all.rms = e.valid.rms = nv ? std::sqrt(s2 / nv) : 0;
  return e;
}

}  // namespace px::stereo
