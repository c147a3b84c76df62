#pragma once
// A tiny posed-image dataset written both as transforms_train.json and as a
// COLMAP text model (sparse/0) over the same images/, for the loader tests.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>

#include "core/image.h"
#include "core/log.h"
#include "io/cameras.h"
#include "io/image_io.h"

namespace px::test {

// Ten cameras on a ring looking at the origin; image colour is a smooth
// function of the undistorted normalised coordinates, so an undistorted image
// has colour (0.5 + 0.4 x, 0.5 + 0.4 y, 0.5) at normalised (x, y).
inline io::CameraSet write_camera_scene(const std::filesystem::path& dir, const io::Distortion& dist = {}) {
  io::CameraSet set;
  io::Intrinsics k;
  k.width = 64, k.height = 48, k.fx = 50, k.fy = 52, k.cx = 32.3, k.cy = 23.9;
  k.dist = dist;
  set.intrinsics.push_back(k);
  std::filesystem::create_directories(dir / "images");
  for (int i = 0; i < 10; ++i) {
    double a = 0.6 * i;
    Eigen::Vector3d eye(4 * std::cos(a), 4 * std::sin(a), 1.0 + 0.1 * i);
    Eigen::Vector3d z = -eye.normalized(), x = z.cross(Eigen::Vector3d(0, 0, 1)).normalized(), y = z.cross(x);
    io::CameraView v;
    v.name = strf("v_%02d.png", i);
    v.id = i + 1;
    v.c2w.block<3, 1>(0, 0) = x, v.c2w.block<3, 1>(0, 1) = y, v.c2w.block<3, 1>(0, 2) = z;
    v.c2w.block<3, 1>(0, 3) = eye;
    set.views.push_back(v);
    ImageU8 im(k.width, k.height, 3);
    for (int py = 0; py < k.height; ++py)
      for (int px = 0; px < k.width; ++px) {
        // Normalised distorted -> undistorted by fixed-point iteration (OpenCV's).
        Eigen::Vector2d xd((px + 0.5 - k.cx) / k.fx, (py + 0.5 - k.cy) / k.fy), xu = xd;
        for (int it = 0; it < 50; ++it) {
          double r2 = xu.squaredNorm(), rad = 1 + r2 * (dist.k1 + r2 * dist.k2);
          Eigen::Vector2d t(2 * dist.p1 * xu.x() * xu.y() + dist.p2 * (r2 + 2 * xu.x() * xu.x()),
                            dist.p1 * (r2 + 2 * xu.y() * xu.y()) + 2 * dist.p2 * xu.x() * xu.y());
          xu = (xd - t) / rad;
        }
        double c[3] = {0.5 + 0.4 * xu.x(), 0.5 + 0.4 * xu.y(), 0.5 + 0.02 * i};
        for (int ch = 0; ch < 3; ++ch)
          im.at(px, py, ch) = uint8_t(std::lround(255 * std::clamp(c[ch], 0.0, 1.0)));
      }
    io::write_png((dir / "images" / v.name).string(), im);
  }
  io::write_colmap_text((dir / "sparse" / "0").string(), set);
  io::CameraSet t = set;
  for (auto& v : t.views) v.name = "./images/" + v.name.substr(0, v.name.size() - 4);
  io::write_transforms_json((dir / "transforms_train.json").string(), t, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9});
  return set;
}

}  // namespace px::test
