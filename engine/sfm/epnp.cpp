// EPnP (Lepetit, Moreno-Noguer & Fua, IJCV 2009), declared in solvers.h.
#include <Eigen/Dense>
#include <array>
#include <cmath>
#include <limits>

#include "sfm/solvers.h"

namespace px::sfm {

namespace {

using Mat12 = Eigen::Matrix<double, 12, 12>;
using Vec12 = Eigen::Matrix<double, 12, 1>;
using Mat6x10 = Eigen::Matrix<double, 6, 10>;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Vec4 = Eigen::Vector4d;

// The six pairs of control points whose distances the camera frame must keep.
constexpr std::array<std::array<int, 2>, 6> kPairs = {{{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}}};

// The 10 products b_i b_j in L's column order: b11 b12 b22 b13 b23 b33 b14 b24 b34 b44.
Eigen::Matrix<double, 10, 1> products(const Vec4& b) {
  Eigen::Matrix<double, 10, 1> p;
  p << b[0] * b[0], b[0] * b[1], b[1] * b[1], b[0] * b[2], b[1] * b[2], b[2] * b[2], b[0] * b[3], b[1] * b[3],
      b[2] * b[3], b[3] * b[3];
  return p;
}

// Gauss-Newton on the betas: the camera-frame control points Σ b_i v_i keep
// the world distances rho.
Vec4 refine_betas(const Mat6x10& L, const Vec6& rho, Vec4 b) {
  for (int it = 0; it < 10; ++it) {
    Eigen::Matrix<double, 6, 4> J;
    Vec6 r;
    for (int k = 0; k < 6; ++k) {
      const auto l = L.row(k);
      J(k, 0) = 2 * l[0] * b[0] + l[1] * b[1] + l[3] * b[2] + l[6] * b[3];
      J(k, 1) = l[1] * b[0] + 2 * l[2] * b[1] + l[4] * b[2] + l[7] * b[3];
      J(k, 2) = l[3] * b[0] + l[4] * b[1] + 2 * l[5] * b[2] + l[8] * b[3];
      J(k, 3) = l[6] * b[0] + l[7] * b[1] + l[8] * b[2] + 2 * l[9] * b[3];
      r[k] = rho[k] - l.dot(products(b));
    }
    const Vec4 db = J.colPivHouseholderQr().solve(r);
    if (!db.allFinite()) break;
    b += db;
    if (db.norm() < 1e-12 * b.norm()) break;
  }
  return b;
}

}  // namespace

std::optional<Pose> epnp(std::span<const Vec2> xn, std::span<const Vec3> world) {
  const size_t n = xn.size();
  if (n < 4 || world.size() != n) return std::nullopt;

  // Control points: the centroid and the principal axes, scaled by their spread.
  Vec3 c0 = Vec3::Zero();
  for (const Vec3& X : world) c0 += X;
  c0 /= double(n);
  Mat3 cov = Mat3::Zero();
  for (const Vec3& X : world) cov += (X - c0) * (X - c0).transpose();
  const Eigen::SelfAdjointEigenSolver<Mat3> pca(cov);
  const Vec3 ev = pca.eigenvalues();  // ascending
  // Coplanar or collinear points leave a control point on the centroid: the
  // barycentric coordinates are then undefined (the planar case needs three).
  if (!(ev[0] > 1e-10 * ev[2])) return std::nullopt;
  std::array<Vec3, 4> cw;
  cw[0] = c0;
  for (int i = 0; i < 3; ++i)
    cw[size_t(i + 1)] = c0 + std::sqrt(ev[2 - i] / double(n)) * pca.eigenvectors().col(2 - i);
  Mat3 B;
  for (int i = 0; i < 3; ++i) B.col(i) = cw[size_t(i + 1)] - c0;
  const Mat3 Binv = B.inverse();

  std::vector<Vec4> alpha(n);
  Mat12 MtM = Mat12::Zero();
  for (size_t k = 0; k < n; ++k) {
    const Vec3 a = Binv * (world[k] - c0);
    alpha[k] = Vec4(1 - a.sum(), a[0], a[1], a[2]);
    Eigen::Matrix<double, 2, 12> M;
    for (int j = 0; j < 4; ++j) {
      const double aj = alpha[k][j];
      M.block<1, 3>(0, 3 * j) << aj, 0, -aj * xn[k].x();
      M.block<1, 3>(1, 3 * j) << 0, aj, -aj * xn[k].y();
    }
    MtM += M.transpose() * M;
  }
  // The camera-frame control points lie in the span of MtM's last four singular vectors.
  const Eigen::SelfAdjointEigenSolver<Mat12> null(MtM);
  std::array<Vec12, 4> v;
  for (int i = 0; i < 4; ++i) v[size_t(i)] = null.eigenvectors().col(i);

  Mat6x10 L;
  Vec6 rho;
  for (int k = 0; k < 6; ++k) {
    const auto [a, b] = kPairs[size_t(k)];
    std::array<Vec3, 4> d;
    for (int i = 0; i < 4; ++i)
      d[size_t(i)] = v[size_t(i)].segment<3>(3 * a) - v[size_t(i)].segment<3>(3 * b);
    L.row(k) << d[0].dot(d[0]), 2 * d[0].dot(d[1]), d[1].dot(d[1]), 2 * d[0].dot(d[2]), 2 * d[1].dot(d[2]),
        d[2].dot(d[2]), 2 * d[0].dot(d[3]), 2 * d[1].dot(d[3]), 2 * d[2].dot(d[3]), d[3].dot(d[3]);
    rho[k] = (cw[size_t(a)] - cw[size_t(b)]).squaredNorm();
  }

  // Pose of one set of betas: camera-frame points, the sign that puts them in
  // front, then the rigid alignment to the world points.
  auto pose_of = [&](const Vec4& b, Pose& pose) {
    Vec12 cc = Vec12::Zero();
    for (int i = 0; i < 4; ++i) cc += b[i] * v[size_t(i)];
    std::vector<Vec3> pc(n);
    double zsum = 0;
    for (size_t k = 0; k < n; ++k) {
      pc[k] = Vec3::Zero();
      for (int j = 0; j < 4; ++j) pc[k] += alpha[k][j] * cc.segment<3>(3 * j);
      zsum += pc[k].z();
    }
    if (zsum < 0)
      for (Vec3& p : pc) p = -p;
    Vec3 mc = Vec3::Zero();
    for (const Vec3& p : pc) mc += p;
    mc /= double(n);
    Mat3 H = Mat3::Zero();
    for (size_t k = 0; k < n; ++k) H += (pc[k] - mc) * (world[k] - c0).transpose();
    const Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Mat3 R = svd.matrixU() * svd.matrixV().transpose();
    if (R.determinant() < 0) {
      Mat3 U = svd.matrixU();
      U.col(2) = -U.col(2);
      R = U * svd.matrixV().transpose();
    }
    pose.q = Eigen::Quaterniond(R).normalized();
    pose.t = mc - R * c0;
    double err = 0;
    for (size_t k = 0; k < n; ++k) {
      const Vec3 X = pose.apply(world[k]);
      err += X.z() > 0 ? (X.hnormalized() - xn[k]).squaredNorm() : 1.0;
    }
    return std::isfinite(err) ? err : std::numeric_limits<double>::infinity();
  };

  // The three approximations of the paper (one, two and three null vectors
  // dominant), each refined by Gauss-Newton; the best reprojection wins.
  std::array<Vec4, 3> starts;
  {
    Eigen::Matrix<double, 6, 4> A;
    A << L.col(0), L.col(1), L.col(3), L.col(6);
    const Vec4 s = A.colPivHouseholderQr().solve(rho);  // b11 b12 b13 b14
    const double b1 = std::sqrt(std::abs(s[0]));
    starts[0] =
        s[0] < 0 ? Vec4(b1, -s[1] / b1, -s[2] / b1, -s[3] / b1) : Vec4(b1, s[1] / b1, s[2] / b1, s[3] / b1);
  }
  {
    Eigen::Matrix<double, 6, 3> A;
    A << L.col(0), L.col(1), L.col(2);
    const Vec3 s = A.colPivHouseholderQr().solve(rho);  // b11 b12 b22
    double b1 = std::sqrt(std::abs(s[0])), b2 = std::sqrt(std::abs(s[2]));
    if (s[1] < 0) b1 = -b1;
    starts[1] = Vec4(b1, b2, 0, 0);
  }
  {
    Eigen::Matrix<double, 6, 5> A;
    A << L.col(0), L.col(1), L.col(2), L.col(3), L.col(4);
    const Eigen::Matrix<double, 5, 1> s = A.colPivHouseholderQr().solve(rho);  // b11 b12 b22 b13 b23
    double b1 = std::sqrt(std::abs(s[0])), b2 = std::sqrt(std::abs(s[2]));
    if (s[1] < 0) b1 = -b1;
    starts[2] = Vec4(b1, b2, b1 != 0 ? s[3] / b1 : 0, 0);
  }
  std::optional<Pose> best;
  double best_err = std::numeric_limits<double>::infinity();
  for (const Vec4& s : starts) {
    if (!s.allFinite()) continue;
    Pose p;
    const double err = pose_of(refine_betas(L, rho, s), p);
    if (err < best_err) best_err = err, best = p;
  }
  return best;
}

}  // namespace px::sfm
