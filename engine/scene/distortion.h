#pragma once
// OpenCV radial-tangential distortion on normalised image coordinates.
// TODO(dedupe): engine/geometry (branch calib) owns the project's distortion
// model; replace these with it once merged. Mirrors shaders/scene/scene_common.glsl.
#include <Eigen/Core>

#include "io/cameras.h"

namespace px::scene {

inline Eigen::Vector2d distort(const Eigen::Vector2d& x, const io::Distortion& d) {
  double r2 = x.squaredNorm();
  double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
  double xy = x.x() * x.y();
  return {x.x() * radial + 2 * d.p1 * xy + d.p2 * (r2 + 2 * x.x() * x.x()),
          x.y() * radial + d.p1 * (r2 + 2 * x.y() * x.y()) + 2 * d.p2 * xy};
}

// Fixed-point inverse (OpenCV undistortPoints), 20 iterations.
inline Eigen::Vector2d undistort(const Eigen::Vector2d& xd, const io::Distortion& d) {
  Eigen::Vector2d x = xd;
  for (int i = 0; i < 20; ++i) {
    double r2 = x.squaredNorm();
    double radial = 1 + r2 * (d.k1 + r2 * (d.k2 + r2 * d.k3));
    double xy = x.x() * x.y();
    Eigen::Vector2d tang(2 * d.p1 * xy + d.p2 * (r2 + 2 * x.x() * x.x()), d.p1 * (r2 + 2 * x.y() * x.y()) + 2 * d.p2 * xy);
    x = (xd - tang) / radial;
  }
  return x;
}

// Pixel of a camera-space point (z > 0), with distortion.
inline Eigen::Vector2d project(const io::Intrinsics& k, const Eigen::Vector3d& pc) {
  Eigen::Vector2d x(pc.x() / pc.z(), pc.y() / pc.z());
  if (k.dist.any()) x = distort(x, k.dist);
  return {k.fx * x.x() + k.cx, k.fy * x.y() + k.cy};
}

}  // namespace px::scene
