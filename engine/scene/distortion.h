#pragma once
// The scene cameras' lens model is engine/geometry's (OpenCV's
// radial-tangential); these adapt io::Distortion to it. The renderer's GPU
// side mirrors distort() in shaders/scene/scene_common.glsl.
#include <Eigen/Core>

#include "geometry/camera.h"
#include "io/cameras.h"

namespace px::scene {

inline geometry::Distortion lens(const io::Distortion& d) {
  return geometry::Distortion::opencv(d.k1, d.k2, d.p1, d.p2, d.k3);
}

// Normalised undistorted -> distorted, and its inverse.
inline Eigen::Vector2d distort(const Eigen::Vector2d& x, const io::Distortion& d) {
  return lens(d).distort(x);
}
inline Eigen::Vector2d undistort(const Eigen::Vector2d& xd, const io::Distortion& d) {
  return lens(d).undistort(xd);
}

// Pixel of a camera-space point (z > 0), with distortion.
inline Eigen::Vector2d project(const io::Intrinsics& k, const Eigen::Vector3d& pc) {
  Eigen::Vector2d x(pc.x() / pc.z(), pc.y() / pc.z());
  if (k.dist.any()) x = distort(x, k.dist);
  return {k.fx * x.x() + k.cx, k.fy * x.y() + k.cy};
}

}  // namespace px::scene
