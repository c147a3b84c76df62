#pragma once
// Analytic chessboard renderer for tests: each pixel is supersampled, every
// sample's ray is undistorted exactly and intersected with the board plane,
// so the true corner positions are the board points projected by the camera.
#include <cmath>
#include <random>

#include "calib/calibrate.h"
#include "core/image.h"

namespace px::test {

struct BoardScene {
  int cols = 9, rows = 6;  // inner corners
  double square = 1.0;     // board units
  double margin = 1.0;     // white paper around the squares, in squares
  uint8_t dark = 40, bright = 200, background = 90;
};

// Per-pixel sample rays of a camera, shared by all views rendered with it.
class RayCache {
 public:
  RayCache(const calib::Camera& cam, int ss)
      : cam_(cam), ss_(ss), rays_(size_t(cam.width) * cam.height * ss * ss) {
    size_t k = 0;
    for (int y = 0; y < cam.height; ++y)
      for (int x = 0; x < cam.width; ++x)
        for (int sy = 0; sy < ss; ++sy)
          for (int sx = 0; sx < ss; ++sx)
            rays_[k++] = cam.unproject(calib::Vec2(x - 0.5 + (sx + 0.5) / ss, y - 0.5 + (sy + 0.5) / ss));
  }
  ImageU8 render(const BoardScene& b, const calib::Pose& pose, double noise = 0, unsigned seed = 1) const {
    ImageU8 im(cam_.width, cam_.height, 1);
    const calib::Mat3 Rt = pose.R().transpose();
    const calib::Vec3 o = -Rt * pose.t;  // camera centre in board coordinates
    std::mt19937 rng(seed);
    std::normal_distribution<double> n(0, noise);
    size_t k = 0;
    for (int y = 0; y < cam_.height; ++y)
      for (int x = 0; x < cam_.width; ++x) {
        double acc = 0;
        for (int s = 0; s < ss_ * ss_; ++s) {
          const calib::Vec3 d = Rt * calib::Vec3(rays_[k].x(), rays_[k].y(), 1);
          ++k;
          double v = b.background;
          if (std::abs(d.z()) > 1e-12) {
            const double t = -o.z() / d.z();
            if (t > 0) {
              const double X = (o.x() + t * d.x()) / b.square, Y = (o.y() + t * d.y()) / b.square;
              if (X > -1 - b.margin && X < b.cols + b.margin && Y > -1 - b.margin && Y < b.rows + b.margin) {
                v = b.bright;
                if (X > -1 && X < b.cols && Y > -1 && Y < b.rows)
                  v = (int(std::floor(X)) + int(std::floor(Y))) % 2 == 0 ? b.dark : b.bright;
              }
            }
          }
          acc += v;
        }
        const double val = acc / (ss_ * ss_) + (noise > 0 ? n(rng) : 0);
        im.at(x, y) = uint8_t(std::clamp(std::lround(val), 0l, 255l));
      }
    return im;
  }

 private:
  calib::Camera cam_;
  int ss_;
  std::vector<calib::Vec2> rays_;
};

inline calib::Camera test_camera(int w = 320, int h = 240) {
  calib::Camera c;
  c.width = w, c.height = h;
  c.k = {0.9 * w, 0.9 * w * 1.002, 0.5 * w + 3.2, 0.5 * h - 2.1};
  c.d.c = {-0.12, 0.05, 0.0008, -0.0005, -0.01, 0, 0, 0};
  return c;
}

// A board pose looking at the board from distance z with tilts (radians),
// centred on the board.
inline calib::Pose board_pose(const BoardScene& b, double z, double rx, double ry, double rz, double dx = 0,
                              double dy = 0) {
  const calib::Mat3 R = geometry::rodrigues(calib::Vec3(rx, 0, 0)) *
                        geometry::rodrigues(calib::Vec3(0, ry, 0)) *
                        geometry::rodrigues(calib::Vec3(0, 0, rz));
  const calib::Vec3 centre((b.cols - 1) * b.square / 2, (b.rows - 1) * b.square / 2, 0);
  calib::Pose p;
  p.r = geometry::rodrigues(R);
  p.t = calib::Vec3(dx, dy, z) - R * centre;
  return p;
}

}  // namespace px::test
