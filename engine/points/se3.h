#pragma once
// Small SE(3) helpers shared by the registration solvers (ICP/GICP, NDT).
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "points/registration.h"

namespace px::points::detail {

inline Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

// (omega, v) -> 4x4 with Rodrigues rotation and translation v.
inline Eigen::Matrix4d se3_exp(const Vector6d& x) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  Eigen::Vector3d w = x.head<3>();
  double th = w.norm();
  T.block<3, 3>(0, 0) = th < 1e-12 ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() + skew(w))
                                   : Eigen::AngleAxisd(th, w / th).toRotationMatrix();
  T.block<3, 1>(0, 3) = x.tail<3>();
  return T;
}

}  // namespace px::points::detail
