#include "geometry/camera.h"

#include <Eigen/Geometry>
#include <Eigen/LU>
#include <cmath>

namespace px::geometry {

bool Distortion::is_zero() const {
  for (double v : c)
    if (v != 0) return false;
  return true;
}

Vec2 Distortion::distort(const Vec2& p) const {
  const double x = p.x(), y = p.y(), r2 = x * x + y * y, r4 = r2 * r2, r6 = r4 * r2;
  const double num = 1 + c[0] * r2 + c[1] * r4 + c[4] * r6;
  const double den = 1 + c[5] * r2 + c[6] * r4 + c[7] * r6;
  const double rad = num / den;
  return {x * rad + 2 * c[2] * x * y + c[3] * (r2 + 2 * x * x),
          y * rad + c[2] * (r2 + 2 * y * y) + 2 * c[3] * x * y};
}

Vec2 Distortion::undistort(const Vec2& xd) const {
  if (is_zero()) return xd;
  Vec2 x = xd;
  for (int it = 0; it < 20; ++it) {
    const double r2 = x.squaredNorm(), r4 = r2 * r2, r6 = r4 * r2;
    const double rad = (1 + c[5] * r2 + c[6] * r4 + c[7] * r6) / (1 + c[0] * r2 + c[1] * r4 + c[4] * r6);
    const Vec2 tang(2 * c[2] * x.x() * x.y() + c[3] * (r2 + 2 * x.x() * x.x()),
                    c[2] * (r2 + 2 * x.y() * x.y()) + 2 * c[3] * x.x() * x.y());
    const Vec2 nx = (xd - tang) * rad;
    if (!std::isfinite(nx.x()) || !std::isfinite(nx.y())) break;
    x = nx;
  }
  // Newton polish with a numeric Jacobian.
  for (int it = 0; it < 5; ++it) {
    const Vec2 r = distort(x) - xd;
    if (r.norm() < 1e-14) break;
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (distort(x + Vec2(h, 0)) - distort(x - Vec2(h, 0))) / (2 * h);
    J.col(1) = (distort(x + Vec2(0, h)) - distort(x - Vec2(0, h))) / (2 * h);
    if (std::abs(J.determinant()) < 1e-12) break;
    x -= J.inverse() * r;
  }
  return x;
}

Mat3 Intrinsics::K() const {
  Mat3 K;
  K << fx, 0, cx, 0, fy, cy, 0, 0, 1;
  return K;
}

Vec2 Camera::project(const Vec3& Xc) const {
  const Vec2 xd = d.distort(Vec2(Xc.x() / Xc.z(), Xc.y() / Xc.z()));
  return {k.fx * xd.x() + k.cx, k.fy * xd.y() + k.cy};
}

Vec2 Camera::unproject(const Vec2& p) const {
  return d.undistort(Vec2((p.x() - k.cx) / k.fx, (p.y() - k.cy) / k.fy));
}

Mat3 rodrigues(const Vec3& r) {
  const double th = r.norm();
  if (th < 1e-300) return Mat3::Identity();
  return Eigen::AngleAxisd(th, r / th).toRotationMatrix();
}

Vec3 rodrigues(const Mat3& R) {
  const Eigen::AngleAxisd aa(R);
  return aa.axis() * aa.angle();
}

}  // namespace px::geometry
