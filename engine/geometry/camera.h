#pragma once
// Pinhole camera with OpenCV's distortion model, shared by calib, stereo,
// scenes and splat. Pixel centres are at integer coordinates (OpenCV's
// convention): the top-left pixel's centre is (0, 0).
//
//   x' = X/Z, y' = Y/Z, r2 = x'^2 + y'^2
//   radial = (1 + k1 r2 + k2 r4 + k3 r6) / (1 + k4 r2 + k5 r4 + k6 r6)
//   x'' = x' radial + 2 p1 x'y' + p2 (r2 + 2x'^2)
//   y'' = y' radial + p1 (r2 + 2y'^2) + 2 p2 x'y'
//   u = fx x'' + cx,  v = fy y'' + cy
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>

namespace px::geometry {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// OpenCV order: k1 k2 p1 p2 k3 k4 k5 k6. k4-k6 (the rational denominator) are
// zero for the plain 5-coefficient model.
struct Distortion {
  std::array<double, 8> c{};  // OpenCV order: k1 k2 p1 p2 k3 k4 k5 k6
  // The five-coefficient model of COLMAP OPENCV / instant-ngp / io::Distortion.
  static Distortion opencv(double k1, double k2, double p1, double p2, double k3 = 0) {
    return Distortion{{k1, k2, p1, p2, k3, 0, 0, 0}};
  }
  bool rational() const { return c[5] != 0 || c[6] != 0 || c[7] != 0; }
  bool is_zero() const;
  // Normalised undistorted -> normalised distorted.
  Vec2 distort(const Vec2& xn) const;
  // Inverse of distort() by fixed-point iteration (as cv::undistortPoints), then
  // Gauss-Newton polish so strong distortion still converges to ~1e-12.
  Vec2 undistort(const Vec2& xd) const;
};

struct Intrinsics {
  double fx = 1, fy = 1, cx = 0, cy = 0;
  Mat3 K() const;
  static Intrinsics from_K(const Mat3& K) { return {K(0, 0), K(1, 1), K(0, 2), K(1, 2)}; }
};

struct Camera {
  int width = 0, height = 0;
  Intrinsics k;
  Distortion d;
  // Camera-frame point -> pixel (distorted).
  Vec2 project(const Vec3& Xc) const;
  // Pixel -> normalised undistorted image coordinates (x/z, y/z).
  Vec2 unproject(const Vec2& px) const;
};

// Axis-angle <-> rotation matrix.
Mat3 rodrigues(const Vec3& r);
Vec3 rodrigues(const Mat3& R);

}  // namespace px::geometry
