#include "calib/rectify.h"

#include <algorithm>
#include <cfloat>
#include <cmath>

#include "core/error.h"

namespace px::calib {

void RectifyOptions::check() const {
  check_option(alpha == -1 || (alpha >= 0 && alpha <= 1), "alpha", "must be -1 or in [0, 1]");
  check_option(width >= 0 && height >= 0 && (width > 0) == (height > 0), "size", "both 0 or both positive");
}

namespace {

struct RectF {
  double x, y, w, h;
};

// Inner (all valid) and outer (all source) rectangles of the rectified image,
// from a 9x9 grid of source pixels (cv::icvGetRectangles).
void get_rectangles(const Camera& cam, const Mat3& Rr, const Mat34& P, RectF& inner, RectF& outer) {
  const int N = 9;
  double ix0 = -DBL_MAX, ix1 = DBL_MAX, iy0 = -DBL_MAX, iy1 = DBL_MAX;
  double ox0 = DBL_MAX, ox1 = -DBL_MAX, oy0 = DBL_MAX, oy1 = -DBL_MAX;
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x) {
      const Vec2 p =
          rectify_point(cam, Rr, P, Vec2(x * (cam.width - 1.0) / (N - 1), y * (cam.height - 1.0) / (N - 1)));
      ox0 = std::min(ox0, p.x()), ox1 = std::max(ox1, p.x());
      oy0 = std::min(oy0, p.y()), oy1 = std::max(oy1, p.y());
      if (x == 0) ix0 = std::max(ix0, p.x());
      if (x == N - 1) ix1 = std::min(ix1, p.x());
      if (y == 0) iy0 = std::max(iy0, p.y());
      if (y == N - 1) iy1 = std::min(iy1, p.y());
    }
  inner = {ix0, iy0, ix1 - ix0, iy1 - iy0};
  outer = {ox0, oy0, ox1 - ox0, oy1 - oy0};
}

Roi clip_roi(int x, int y, int w, int h, int W, int H) {
  const int x0 = std::max(x, 0), y0 = std::max(y, 0);
  const int x1 = std::min(x + w, W), y1 = std::min(y + h, H);
  if (x1 <= x0 || y1 <= y0) return {};
  return {x0, y0, x1 - x0, y1 - y0};
}

}  // namespace

Vec2 rectify_point(const Camera& cam, const Mat3& Rr, const Mat34& P, const Vec2& px) {
  const Vec2 xn = cam.unproject(px);
  const Vec3 X = Rr * Vec3(xn.x(), xn.y(), 1);
  const Vec3 u = P.leftCols<3>() * X;
  return {u.x() / u.z(), u.y() / u.z()};
}

Rectification stereo_rectify(const Camera& left, const Camera& right, const Mat3& R, const Vec3& T,
                             const RectifyOptions& opt) {
  opt.check();
  if (left.width != right.width || left.height != right.height)
    throw Error("stereo rectify: left and right images differ in size");
  const int W = left.width, H = left.height;
  Rectification out;
  out.width = opt.width ? opt.width : W;
  out.height = opt.height ? opt.height : H;
  // Split the rotation in half so both cameras turn equally, then turn both
  // so the baseline lies on the x (or y) axis.
  const Mat3 r_r = geometry::rodrigues(Vec3(-0.5 * geometry::rodrigues(R)));
  const Vec3 t = r_r * T;
  const int idx = std::abs(t.x()) > std::abs(t.y()) ? 0 : 1;
  out.vertical = idx == 1;
  const double c = t[idx], nt = t.norm();
  Vec3 uu = Vec3::Zero();
  uu[idx] = c > 0 ? 1 : -1;
  Vec3 ww = t.cross(uu);
  const double nw = ww.norm();
  if (nw > 0) ww *= std::acos(std::abs(c) / nt) / nw;
  const Mat3 wR = geometry::rodrigues(ww);
  out.R1 = wR * r_r.transpose();
  out.R2 = wR * r_r;
  const Vec3 t2 = out.R2 * T;

  const double ratio = idx == 1 ? double(out.width) / W / 2 : double(out.height) / H / 2;
  double fc = (idx == 1 ? left.k.fx + right.k.fx : left.k.fy + right.k.fy) * ratio;
  Vec2 cc[2];
  for (int k = 0; k < 2; ++k) {
    const Camera& cam = k == 0 ? left : right;
    const Mat3& Rk = k == 0 ? out.R1 : out.R2;
    Vec2 avg = Vec2::Zero();
    for (int i = 0; i < 4; ++i) {
      const Vec2 corner((i % 2) * (W - 1.0), (i / 2) * (H - 1.0));
      const Vec2 xn = cam.unproject(corner);
      const Vec3 X = Rk * Vec3(xn.x(), xn.y(), 1);
      avg += fc * Vec2(X.x() / X.z(), X.y() / X.z());
    }
    avg /= 4;
    cc[k] = Vec2((W - 1) / 2.0, (H - 1) / 2.0) - avg;
  }
  if (opt.zero_disparity) {
    cc[0] = cc[1] = 0.5 * (cc[0] + cc[1]);
  } else {
    cc[0][1 - idx] = cc[1][1 - idx] = 0.5 * (cc[0][1 - idx] + cc[1][1 - idx]);
  }
  auto make_P = [&](const Vec2& c2, double f, double tx) {
    Mat34 P = Mat34::Zero();
    P(0, 0) = P(1, 1) = f;
    P(0, 2) = c2.x(), P(1, 2) = c2.y(), P(2, 2) = 1;
    P(idx, 3) = tx;
    return P;
  };
  Mat34 P1 = make_P(cc[0], fc, 0), P2 = make_P(cc[1], fc, t2[idx] * fc);
  RectF in1, out1, in2, out2;
  get_rectangles(left, out.R1, P1, in1, out1);
  get_rectangles(right, out.R2, P2, in2, out2);

  const double sw = double(out.width) / W, sh = double(out.height) / H;
  const Vec2 c1(sw * cc[0].x(), sh * cc[0].y()), c2(sw * cc[1].x(), sh * cc[1].y());
  double s = 1;
  const double nW = out.width, nH = out.height;
  if (opt.alpha >= 0) {
    auto fit = [&](const Vec2& cn, const Vec2& c0, const RectF& r) {
      return std::max({cn.x() / (c0.x() - r.x), cn.y() / (c0.y() - r.y),
                       (nW - 1 - cn.x()) / (r.x + r.w - c0.x()), (nH - 1 - cn.y()) / (r.y + r.h - c0.y())});
    };
    auto cover = [&](const Vec2& cn, const Vec2& c0, const RectF& r) {
      return std::min({cn.x() / (c0.x() - r.x), cn.y() / (c0.y() - r.y),
                       (nW - 1 - cn.x()) / (r.x + r.w - c0.x()), (nH - 1 - cn.y()) / (r.y + r.h - c0.y())});
    };
    const double s0 = std::max(fit(c1, cc[0], in1), fit(c2, cc[1], in2));
    const double s1 = std::min(cover(c1, cc[0], out1), cover(c2, cc[1], out2));
    s = s0 * (1 - opt.alpha) + s1 * opt.alpha;
  }
  fc *= s;
  out.P1 = make_P(c1, fc, 0);
  out.P2 = make_P(c2, fc, s * t2[idx] * P2(0, 0));
  auto roi = [&](const RectF& r, const Vec2& c0, const Vec2& cn) {
    return clip_roi(int(std::ceil((r.x - c0.x()) * s + cn.x())), int(std::ceil((r.y - c0.y()) * s + cn.y())),
                    int(std::floor(r.w * s)), int(std::floor(r.h * s)), out.width, out.height);
  };
  out.roi1 = roi(in1, cc[0], c1);
  out.roi2 = roi(in2, cc[1], c2);
  const double tq = t2[idx];
  out.Q << 1, 0, 0, -c1.x(), 0, 1, 0, -c1.y(), 0, 0, 0, fc, 0, 0, -1 / tq,
      (idx == 0 ? c1.x() - c2.x() : c1.y() - c2.y()) / tq;
  return out;
}

ImageF rectify_map(const Camera& cam, const Mat3& Rr, const Mat34& P, int width, int height) {
  ImageF map(width, height, 2);
  const Mat3 Rinv = Rr.transpose();
  const double f_x = P(0, 0), f_y = P(1, 1), c_x = P(0, 2), c_y = P(1, 2);
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const Vec3 X = Rinv * Vec3((u - c_x) / f_x, (v - c_y) / f_y, 1);
      Vec2 s(-1, -1);
      if (X.z() > 0) s = cam.project(X);
      map.at(u, v, 0) = float(s.x());
      map.at(u, v, 1) = float(s.y());
    }
  return map;
}

ImageF remap_bilinear(const ImageF& src, const ImageF& map, float border) {
  if (map.channels() != 2) throw Error("remap: map needs 2 channels (x, y)");
  const int C = src.channels(), W = src.width(), H = src.height();
  ImageF out(map.width(), map.height(), C, border);
  for (int v = 0; v < map.height(); ++v)
    for (int u = 0; u < map.width(); ++u) {
      const float x = map.at(u, v, 0), y = map.at(u, v, 1);
      if (!(x >= 0 && y >= 0 && x <= W - 1 && y <= H - 1)) continue;
      // x == W - 1 exactly samples the last column with weight 1.
      const int x0 = std::min(int(x), std::max(W - 2, 0)), y0 = std::min(int(y), std::max(H - 2, 0));
      const float fx = x - x0, fy = y - y0;
      const int x1 = std::min(x0 + 1, W - 1), y1 = std::min(y0 + 1, H - 1);
      for (int c = 0; c < C; ++c)
        out.at(u, v, c) = (1 - fy) * ((1 - fx) * src.at(x0, y0, c) + fx * src.at(x1, y0, c)) +
                          fy * ((1 - fx) * src.at(x0, y1, c) + fx * src.at(x1, y1, c));
    }
  return out;
}

}  // namespace px::calib
