#include "calib/chessboard.h"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <numeric>

#include "core/log.h"

namespace px::calib {

void ChessboardOptions::check() const {
  check_option(cols >= 3 && rows >= 3, "board", "needs at least 3x3 inner corners");
  check_option(cols != rows, "board", "must not be square (the corner order would be ambiguous)");
  check_option(subpix_half >= 1 && subpix_half <= 15, "subpix_half", "must be in 1..15");
}

namespace {

ImageF to_float(const ImageU8& g) {
  ImageF f(g.width(), g.height(), 1);
  const int c = g.channels();
  for (int y = 0; y < g.height(); ++y)
    for (int x = 0; x < g.width(); ++x) {
      float s = 0;
      for (int k = 0; k < c; ++k) s += g.at(x, y, k);
      f.at(x, y) = s / c;
    }
  return f;
}

ImageF gaussian(const ImageF& in, double sigma) {
  const int r = std::max(1, int(std::ceil(3 * sigma)));
  std::vector<float> k(2 * r + 1);
  float sum = 0;
  for (int i = -r; i <= r; ++i) sum += k[i + r] = float(std::exp(-0.5 * i * i / (sigma * sigma)));
  for (float& v : k) v /= sum;
  const int w = in.width(), h = in.height();
  ImageF tmp(w, h, 1), out(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      for (int i = -r; i <= r; ++i) s += k[i + r] * in.at(std::clamp(x + i, 0, w - 1), y);
      tmp.at(x, y) = s;
    }
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float s = 0;
      for (int i = -r; i <= r; ++i) s += k[i + r] * tmp.at(x, std::clamp(y + i, 0, h - 1));
      out.at(x, y) = s;
    }
  return out;
}

double bilinear(const ImageF& im, double x, double y) {
  x = std::clamp(x, 0.0, im.width() - 1.001);
  y = std::clamp(y, 0.0, im.height() - 1.001);
  const int x0 = int(x), y0 = int(y);
  const double fx = x - x0, fy = y - y0;
  const float* r0 = im.row(y0) + x0;
  const float* r1 = im.row(y0 + 1) + x0;
  return (1 - fy) * ((1 - fx) * r0[0] + fx * r0[1]) + fy * ((1 - fx) * r1[0] + fx * r1[1]);
}

// ChESS (Bennett & Lasenby 2014): ring of 16 samples; X-junctions give a large
// "sum" response and small "difference" and mean-offset terms, edges and
// blobs do not.
ImageF chess_response(const ImageF& s, int r) {
  const int w = s.width(), h = s.height();
  ImageF out(w, h, 1, 0.f);
  int ox[16], oy[16];
  for (int n = 0; n < 16; ++n) {
    ox[n] = int(std::lround(r * std::cos(2 * M_PI * n / 16)));
    oy[n] = int(std::lround(r * std::sin(2 * M_PI * n / 16)));
  }
  for (int y = r; y < h - r; ++y)
    for (int x = r; x < w - r; ++x) {
      float I[16], ring = 0;
      for (int n = 0; n < 16; ++n) ring += I[n] = s.at(x + ox[n], y + oy[n]);
      float sr = 0, dr = 0;
      for (int n = 0; n < 4; ++n) sr += std::abs(I[n] + I[n + 8] - I[n + 4] - I[n + 12]);
      for (int n = 0; n < 8; ++n) dr += std::abs(I[n] - I[n + 8]);
      const float local =
          (s.at(x, y) + s.at(x - 1, y) + s.at(x + 1, y) + s.at(x, y - 1) + s.at(x, y + 1)) / 5;
      out.at(x, y) = sr - dr - 16 * std::abs(ring / 16 - local);
    }
  return out;
}

// Mean intensity around p over a small cross of 5 samples.
double sample(const ImageF& im, const Vec2& p, double rad) {
  double v = bilinear(im, p.x(), p.y());
  v += bilinear(im, p.x() + rad, p.y()) + bilinear(im, p.x() - rad, p.y());
  v += bilinear(im, p.x(), p.y() + rad) + bilinear(im, p.x(), p.y() - rad);
  return v / 5;
}

struct Candidate {
  Vec2 p;
  float score;
};

std::vector<Candidate> find_candidates(const ImageF& resp, int nms) {
  float vmax = 0;
  for (size_t i = 0; i < resp.size(); ++i) vmax = std::max(vmax, resp.data()[i]);
  const float thr = std::max(0.05f * vmax, 10.f);
  std::vector<Candidate> c;
  const int w = resp.width(), h = resp.height();
  for (int y = nms; y < h - nms; ++y)
    for (int x = nms; x < w - nms; ++x) {
      const float v = resp.at(x, y);
      if (v < thr) continue;
      bool peak = true;
      for (int dy = -nms; dy <= nms && peak; ++dy)
        for (int dx = -nms; dx <= nms; ++dx) {
          const float u = resp.at(x + dx, y + dy);
          // Ties broken by position so a plateau yields one peak.
          if (u > v || (u == v && (dy < 0 || (dy == 0 && dx < 0)))) {
            peak = false;
            break;
          }
        }
      if (!peak) continue;
      // Parabolic subpixel offset of the response peak.
      auto off = [](float a, float b, float c2) {
        const float d = a - 2 * b + c2;
        return d < 0 ? std::clamp(0.5f * (a - c2) / d, -0.5f, 0.5f) : 0.f;
      };
      const double sx = off(resp.at(x - 1, y), v, resp.at(x + 1, y));
      const double sy = off(resp.at(x, y - 1), v, resp.at(x, y + 1));
      c.push_back({Vec2(x + sx, y + sy), v});
    }
  std::sort(c.begin(), c.end(), [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
  if (c.size() > 1500) c.resize(1500);
  return c;
}

class Detector {
 public:
  Detector(const ImageF& smooth, std::vector<Candidate> cand)
      : s_(smooth), c_(std::move(cand)), used_(c_.size(), 0) {}

  // Is p an X-junction for grid steps u, v: the four squares around it alternate.
  bool is_x(const Vec2& p, const Vec2& u, const Vec2& v) const {
    const double rad = 0.12 * std::min(u.norm(), v.norm());
    const double q1 = sample(s_, p + 0.5 * (u + v), rad), q3 = sample(s_, p - 0.5 * (u + v), rad);
    const double q2 = sample(s_, p + 0.5 * (u - v), rad), q4 = sample(s_, p - 0.5 * (u - v), rad);
    double gap = std::min(q1, q3) - std::max(q2, q4);
    double mean = 0.5 * (q1 + q3 - q2 - q4);
    if (gap < 0) {
      gap = std::min(q2, q4) - std::max(q1, q3);
      mean = -mean;
    }
    return gap > 6 && gap > 0.3 * mean;
  }

  int nearest(const Vec2& p, double tol) const {
    int best = -1;
    double bd = tol * tol;
    for (size_t i = 0; i < c_.size(); ++i) {
      if (used_[i]) continue;
      const double d = (c_[i].p - p).squaredNorm();
      if (d < bd) {
        bd = d;
        best = int(i);
      }
    }
    return best;
  }

  // Grid g[j][i] of candidate indices, grown from seed; empty if no 2x2 start.
  std::vector<std::vector<int>> grow(int seed) {
    std::fill(used_.begin(), used_.end(), 0);
    const Vec2 s = c_[seed].p;
    std::vector<int> order(c_.size());
    std::iota(order.begin(), order.end(), 0);
    std::partial_sort(
        order.begin(), order.begin() + std::min<size_t>(12, order.size()), order.end(),
        [&](int a, int b) { return (c_[a].p - s).squaredNorm() < (c_[b].p - s).squaredNorm(); });
    if (order.size() < 4) return {};
    const int n1 = order[1];
    const Vec2 u = c_[n1].p - s;
    const double d = u.norm();
    if (d < 4) return {};
    int n2 = -1;
    for (size_t k = 2; k < std::min<size_t>(12, order.size()); ++k) {
      const Vec2 w = c_[order[k]].p - s;
      if (w.norm() > 2.0 * d) break;
      if (std::abs(u.dot(w)) / (d * w.norm()) < 0.55) {
        n2 = order[k];
        break;
      }
    }
    if (n2 < 0) return {};
    const Vec2 v = c_[n2].p - s;
    if (!is_x(s, u, v)) return {};
    used_[seed] = used_[n1] = used_[n2] = 1;
    const int n3 = nearest(s + u + v, 0.3 * std::min(d, v.norm()));
    if (n3 < 0) return {};
    used_[n3] = 1;
    std::vector<std::vector<int>> g = {{seed, n1}, {n2, n3}};
    for (bool grew = true; grew;) {
      grew = false;
      for (int side = 0; side < 4; ++side) grew |= extend(g, side);
      if (g.size() > 40 || g[0].size() > 40) break;
    }
    return g;
  }

  const Vec2& pt(int i) const { return c_[i].p; }

 private:
  bool release(const std::vector<int>& ids) {
    for (int i : ids)
      if (i >= 0) used_[i] = 0;
    return false;
  }

  // side: 0 right (+i), 1 left, 2 down (+j), 3 up.
  bool extend(std::vector<std::vector<int>>& g, int side) {
    const int H = int(g.size()), W = int(g[0].size());
    const bool horiz = side < 2;
    const int n = horiz ? H : W, depth = horiz ? W : H;
    auto at = [&](int line, int k) -> const Vec2& {  // k: 0 = the edge element, 1 = one inward...
      int i, j;
      if (horiz) {
        j = line;
        i = side == 0 ? W - 1 - k : k;
      } else {
        i = line;
        j = side == 2 ? H - 1 - k : k;
      }
      return c_[g[j][i]].p;
    };
    std::vector<int> found(n, -1);
    for (int line = 0; line < n; ++line) {
      const Vec2 a = at(line, 0), b = at(line, 1);
      const Vec2 pred = depth >= 3 ? Vec2(3 * a - 3 * b + at(line, 2)) : Vec2(2 * a - b);
      const Vec2 step = pred - a;
      const int k = nearest(pred, 0.3 * std::min(step.norm(), (a - b).norm()));
      if (k < 0) return release(found);
      // Cross-direction step for the X test: towards the neighbouring line.
      const int other = line + 1 < n ? line + 1 : line - 1;
      const Vec2 cross = (at(other, 0) - a) * (other > line ? 1.0 : -1.0);
      if (!is_x(c_[k].p, step, cross)) return release(found);
      found[line] = k;
      used_[k] = 1;  // so two lines cannot claim one candidate
    }
    if (horiz) {
      for (int j = 0; j < H; ++j) {
        if (side == 0) g[j].push_back(found[j]);
        else g[j].insert(g[j].begin(), found[j]);
      }
    } else {
      if (side == 2) g.push_back(found);
      else g.insert(g.begin(), found);
    }
    return true;
  }

 public:
  size_t size() const { return c_.size(); }

 private:
  const ImageF& s_;
  std::vector<Candidate> c_;
  std::vector<char> used_;
};

// Max residual of a DLT homography from grid indices to the points, relative
// to the mean grid step: a grid with a wrongly linked corner fits badly.
double homography_misfit(const std::vector<Vec2>& pts, int W, int H) {
  Eigen::MatrixXd A(2 * W * H, 9);
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i) {
      const int r = 2 * (j * W + i);
      const double x = i, y = j, u = pts[j * W + i].x(), v = pts[j * W + i].y();
      A.row(r) << x, y, 1, 0, 0, 0, -u * x, -u * y, -u;
      A.row(r + 1) << 0, 0, 0, x, y, 1, -v * x, -v * y, -v;
    }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::VectorXd h = svd.matrixV().col(8);
  double worst = 0, step = 0;
  for (int j = 0; j < H; ++j)
    for (int i = 0; i < W; ++i) {
      const double x = i, y = j;
      const double wz = h[6] * x + h[7] * y + h[8];
      const Vec2 p((h[0] * x + h[1] * y + h[2]) / wz, (h[3] * x + h[4] * y + h[5]) / wz);
      worst = std::max(worst, (p - pts[j * W + i]).norm());
      if (i > 0) step += (pts[j * W + i] - pts[j * W + i - 1]).norm();
    }
  step /= (W - 1) * H;
  return worst / step;
}

}  // namespace

void refine_corners(const ImageF& img, std::vector<Vec2>& pts, int half, int max_iter, double eps) {
  const int w = img.width(), h = img.height();
  ImageF gx(w, h, 1, 0.f), gy(w, h, 1, 0.f);
  for (int y = 1; y < h - 1; ++y)
    for (int x = 1; x < w - 1; ++x) {
      gx.at(x, y) = 0.5f * (img.at(x + 1, y) - img.at(x - 1, y));
      gy.at(x, y) = 0.5f * (img.at(x, y + 1) - img.at(x, y - 1));
    }
  std::vector<double> wt(2 * half + 1);
  for (int i = -half; i <= half; ++i) wt[i + half] = std::exp(-double(i * i) / (half * half));
  for (Vec2& p0 : pts) {
    Vec2 p = p0;
    for (int it = 0; it < max_iter; ++it) {
      Eigen::Matrix2d A = Eigen::Matrix2d::Zero();
      Eigen::Vector2d b = Eigen::Vector2d::Zero();
      for (int dy = -half; dy <= half; ++dy)
        for (int dx = -half; dx <= half; ++dx) {
          const Vec2 q = p + Vec2(dx, dy);
          const double ex = bilinear(gx, q.x(), q.y()), ey = bilinear(gy, q.x(), q.y());
          const double ww = wt[dx + half] * wt[dy + half];
          Eigen::Matrix2d G;
          G << ex * ex, ex * ey, ex * ey, ey * ey;
          A += ww * G;
          // Offsets relative to p keep the sums well conditioned.
          b += ww * G * Vec2(dx, dy);
        }
      if (std::abs(A.determinant()) < 1e-12 * A.squaredNorm()) break;
      const Vec2 delta = A.inverse() * b;
      p += delta;
      if (delta.norm() < eps) break;
    }
    // A point that wandered off its window has no corner there: keep the original.
    if ((p - p0).cwiseAbs().maxCoeff() <= half && std::isfinite(p.x()) && std::isfinite(p.y())) p0 = p;
  }
}

Chessboard detect_chessboard(const ImageU8& gray, const ChessboardOptions& opt) {
  opt.check();
  Chessboard out;
  out.cols = opt.cols;
  out.rows = opt.rows;
  if (gray.width() < 16 || gray.height() < 16) return out;
  const ImageF raw = to_float(gray);
  const ImageF smooth = gaussian(raw, 1.0);
  const int big = std::max(opt.cols, opt.rows), small = std::min(opt.cols, opt.rows);
  // Two ring radii: 5 suits squares of ~12-60 px, 3 rescues small boards.
  for (int r : {5, 3}) {
    Detector det(smooth, find_candidates(chess_response(smooth, r), r));
    std::vector<char> tried(det.size(), 0);
    const int seeds = std::min<int>(int(det.size()), 60);
    for (int seed = 0; seed < seeds; ++seed) {
      if (tried[seed]) continue;
      auto g = det.grow(seed);
      if (g.empty()) continue;
      for (auto& row : g)
        for (int id : row) tried[id] = 1;
      int H = int(g.size()), W = int(g[0].size());
      if (std::max(W, H) > big || std::min(W, H) > small) {
        log::debug("chessboard: grid %dx%d is larger than the board %dx%d: rejected", W, H, opt.cols,
                   opt.rows);
        return out;
      }
      if (!((W == big && H == small) || (W == small && H == big))) continue;
      // Transpose so i runs along the long side.
      if (W != opt.cols) {
        std::vector<std::vector<int>> t(W, std::vector<int>(H));
        for (int j = 0; j < H; ++j)
          for (int i = 0; i < W; ++i) t[i][j] = g[j][i];
        g = std::move(t);
        std::swap(W, H);
      }
      std::vector<Vec2> p(W * H);
      for (int j = 0; j < H; ++j)
        for (int i = 0; i < W; ++i) p[j * W + i] = det.pt(g[j][i]);
      auto P = [&](int i, int j) -> Vec2& { return p[j * W + i]; };
      // Right-handed in the image: flip rows otherwise.
      const Vec2 u = P(1, 0) - P(0, 0), v = P(0, 1) - P(0, 0);
      if (u.x() * v.y() - u.y() * v.x() < 0)
        for (int j = 0; j < H / 2; ++j)
          for (int i = 0; i < W; ++i) std::swap(P(i, j), P(i, H - 1 - j));
      // Cell colours must alternate; cell (0,0) is made dark by a 180 degree turn.
      std::vector<double> cell((W - 1) * (H - 1));
      for (int j = 0; j + 1 < H; ++j)
        for (int i = 0; i + 1 < W; ++i) {
          const Vec2 c = 0.25 * (P(i, j) + P(i + 1, j) + P(i, j + 1) + P(i + 1, j + 1));
          cell[j * (W - 1) + i] = sample(smooth, c, 0.1 * (P(i + 1, j) - P(i, j)).norm());
        }
      double even = 0, odd = 0;
      for (int j = 0; j + 1 < H; ++j)
        for (int i = 0; i + 1 < W; ++i) ((i + j) % 2 ? odd : even) += cell[j * (W - 1) + i];
      const bool even_dark =
          even / std::ceil((W - 1) * (H - 1) / 2.0) < odd / std::floor((W - 1) * (H - 1) / 2.0);
      double max_dark = -1e9, min_bright = 1e9;
      for (int j = 0; j + 1 < H; ++j)
        for (int i = 0; i + 1 < W; ++i) {
          const double c = cell[j * (W - 1) + i];
          const bool is_dark = ((i + j) % 2 == 0) == even_dark;
          if (is_dark) max_dark = std::max(max_dark, c);
          else min_bright = std::min(min_bright, c);
        }
      if (min_bright <= max_dark) {
        log::debug("chessboard: cell colours do not alternate: rejected");
        continue;
      }
      if (homography_misfit(p, W, H) > 0.5) {
        log::debug("chessboard: grid does not fit a homography: rejected");
        continue;
      }
      const bool flip = (W + H) % 2 == 1 ? !even_dark : P(0, 0).squaredNorm() > P(W - 1, H - 1).squaredNorm();
      if (flip) std::reverse(p.begin(), p.end());
      double min_step = 1e9;
      for (int j = 0; j < H; ++j)
        for (int i = 0; i < W; ++i) {
          if (i > 0) min_step = std::min(min_step, (P(i, j) - P(i - 1, j)).norm());
          if (j > 0) min_step = std::min(min_step, (P(i, j) - P(i, j - 1)).norm());
        }
      // The window must stay inside the squares around the corner.
      if (opt.refine) refine_corners(raw, p, std::min(opt.subpix_half, std::max(2, int(0.4 * min_step))));
      out.found = true;
      out.corners = std::move(p);
      return out;
    }
  }
  return out;
}

}  // namespace px::calib
