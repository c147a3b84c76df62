#include "sfm/solvers.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <array>
#include <cmath>
#include <complex>
#include <limits>

namespace px::sfm {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
using Vec9 = Eigen::Matrix<double, 9, 1>;

Mat3 skew(const Vec3& v) {
  Mat3 m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Mat3 from_row_major(const Vec9& v) {
  return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(v.data());
}

// The nearest rotation (Frobenius) to m.
Mat3 nearest_rotation(const Mat3& m) {
  Eigen::JacobiSVD<Mat3> svd(m, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  d(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixU() * d * svd.matrixV().transpose();
}

Pose make_pose(const Mat3& R, const Vec3& t) {
  Pose p;
  p.q = Eigen::Quaterniond(R).normalized();
  p.t = t;
  return p;
}

// Real roots of c[0] x^n + ... + c[n] (companion matrix), polished by Newton steps.
std::vector<double> real_roots(std::vector<double> c) {
  double scale = 0;
  for (double v : c) scale = std::max(scale, std::abs(v));
  if (scale == 0 || !std::isfinite(scale)) return {};
  while (!c.empty() && std::abs(c.front()) <= 1e-12 * scale) c.erase(c.begin());
  const int n = int(c.size()) - 1;
  if (n < 1) return {};
  Eigen::MatrixXd comp = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i) comp(0, i) = -c[i + 1] / c[0];
  for (int i = 1; i < n; ++i) comp(i, i - 1) = 1;
  Eigen::EigenSolver<Eigen::MatrixXd> es(comp, false);
  std::vector<double> roots;
  for (int i = 0; i < n; ++i) {
    std::complex<double> z = es.eigenvalues()[i];
    if (std::abs(z.imag()) > 1e-8 * std::max(1.0, std::abs(z.real()))) continue;
    double x = z.real();
    for (int it = 0; it < 2; ++it) {
      double f = 0, df = 0;
      for (double ci : c) df = df * x + f, f = f * x + ci;
      if (df != 0) x -= f / df;
    }
    roots.push_back(x);
  }
  return roots;
}

// Real roots g of det(A + g B) = 0, a cubic interpolated from four values.
std::vector<double> pencil_roots(const Mat3& A, const Mat3& B) {
  auto d = [&](double g) { return (A + g * B).determinant(); };
  const double f0 = d(0), f1 = d(1), fm1 = d(-1), f2 = d(2);
  const double c2 = (f1 + fm1) / 2 - f0, c3 = (f2 - 4 * c2 - f0 - (f1 - fm1)) / 6, c1 = (f1 - fm1) / 2 - c3;
  return real_roots({c3, c2, c1, f0});
}

// The right singular vectors of the `nullity` smallest singular values of A
// (columns of the result); nothing when A's rank is below cols - nullity.
std::optional<Eigen::MatrixXd> null_space(const Eigen::MatrixXd& A, int nullity) {
  const int rank = int(A.cols()) - nullity;
  if (A.rows() < rank) return std::nullopt;
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  if (!(s[rank - 1] > 1e-9 * s[0])) return std::nullopt;
  return Eigen::MatrixXd(svd.matrixV().rightCols(nullity));
}

// Hartley normalisation: centroid at the origin, mean distance sqrt(2).
struct Normalised {
  std::vector<Vec2> p;
  Mat3 T = Mat3::Identity();
};

Normalised normalise(std::span<const Vec2> pts) {
  Normalised n;
  Vec2 c = Vec2::Zero();
  for (auto& p : pts) c += p;
  c /= double(pts.size());
  double d = 0;
  for (auto& p : pts) d += (p - c).norm();
  d /= double(pts.size());
  const double s = d > 0 ? std::sqrt(2.0) / d : 1.0;
  n.T << s, 0, -s * c.x(), 0, s, -s * c.y(), 0, 0, 1;
  for (auto& p : pts) n.p.push_back(s * (p - c));
  return n;
}

// Rows kron(x2, x1) of x2^T M x1 = 0 for M in row-major order.
Eigen::MatrixXd epipolar_system(std::span<const Vec2> x1, std::span<const Vec2> x2) {
  Eigen::MatrixXd A(x1.size(), 9);
  for (size_t i = 0; i < x1.size(); ++i) {
    const Vec3 a = x1[i].homogeneous(), b = x2[i].homogeneous();
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) A(i, 3 * r + c) = b[r] * a[c];
  }
  return A;
}

// Polynomials in (x, y, z) of degree <= 3 as 20 coefficients in the five-point
// solver's GRevLex order: x^3 x^2y x^2z xy^2 xyz xz^2 y^3 y^2z yz^2 z^3 | x^2 xy xz
// y^2 yz z^2 x y z 1. The last ten form the action matrix's basis.
using Poly = std::array<double, 20>;
constexpr int kMonomials[20][3] = {{3, 0, 0}, {2, 1, 0}, {2, 0, 1}, {1, 2, 0}, {1, 1, 1},
                                   {1, 0, 2}, {0, 3, 0}, {0, 2, 1}, {0, 1, 2}, {0, 0, 3},
                                   {2, 0, 0}, {1, 1, 0}, {1, 0, 1}, {0, 2, 0}, {0, 1, 1},
                                   {0, 0, 2}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0}};

int monomial_index(int a, int b, int c) {
  for (int i = 0; i < 20; ++i)
    if (kMonomials[i][0] == a && kMonomials[i][1] == b && kMonomials[i][2] == c) return i;
  return -1;
}

// product_index[i][j]: the monomial i * j, -1 above degree 3.
const std::array<std::array<int, 20>, 20>& product_table() {
  static const auto table = [] {
    std::array<std::array<int, 20>, 20> t{};
    for (int i = 0; i < 20; ++i)
      for (int j = 0; j < 20; ++j)
        t[i][j] = monomial_index(kMonomials[i][0] + kMonomials[j][0], kMonomials[i][1] + kMonomials[j][1],
                                 kMonomials[i][2] + kMonomials[j][2]);
    return t;
  }();
  return table;
}

Poly operator*(const Poly& a, const Poly& b) {
  const auto& t = product_table();
  Poly r{};
  for (int i = 0; i < 20; ++i) {
    if (a[i] == 0) continue;
    for (int j = 0; j < 20; ++j)
      if (b[j] != 0) r[t[i][j]] += a[i] * b[j];
  }
  return r;
}
Poly operator+(Poly a, const Poly& b) {
  for (int i = 0; i < 20; ++i) a[i] += b[i];
  return a;
}
Poly operator-(Poly a, const Poly& b) {
  for (int i = 0; i < 20; ++i) a[i] -= b[i];
  return a;
}
Poly operator*(double s, Poly a) {
  for (double& v : a) v *= s;
  return a;
}

// The DLT rows x P3 - P1, y P3 - P2 of one view, added to the normal equations.
void add_dlt_view(Eigen::Matrix4d& AtA, const Mat34& P, const Vec2& x) {
  const Eigen::RowVector4d r1 = x.x() * P.row(2) - P.row(0), r2 = x.y() * P.row(2) - P.row(1);
  AtA += r1.transpose() * r1 + r2.transpose() * r2;
}

// The smallest eigenvector of the normal equations, dehomogenised.
std::optional<Vec3> solve_dlt(const Eigen::Matrix4d& AtA) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> es(AtA);
  // A second (near) zero eigenvalue: the rays coincide, no unique point.
  if (!(es.eigenvalues()[1] > 1e-14 * es.eigenvalues()[3])) return std::nullopt;
  const Eigen::Vector4d v = es.eigenvectors().col(0);
  if (std::abs(v[3]) <= 1e-12 * v.head<3>().norm()) return std::nullopt;
  return Vec3(v.head<3>() / v[3]);
}

// x1 <-> x2 with camera 1 at the origin and camera 2 at P2.
std::optional<Vec3> triangulate_pair(const Mat34& P2, const Vec2& x1, const Vec2& x2) {
  Eigen::Matrix4d AtA = Eigen::Matrix4d::Zero();
  add_dlt_view(AtA, Mat34::Identity(), x1);
  add_dlt_view(AtA, P2, x2);
  return solve_dlt(AtA);
}

// Gauss-Newton with Levenberg-Marquardt damping over a manifold: eval(x, r, J)
// fills the residuals and (when J is given) their Jacobian in the local
// parameters at x; plus(x, delta) applies a local step.
template <class State, class Eval, class Plus>
State levenberg_marquardt(State x, Eval eval, Plus plus, int max_iterations) {
  Eigen::VectorXd r, r_new;
  Eigen::MatrixXd J;
  eval(x, r, &J);
  double cost = r.squaredNorm(), lambda = 1e-4;
  for (int it = 0; it < max_iterations && cost > 1e-30; ++it) {
    const Eigen::MatrixXd H = J.transpose() * J;
    const Eigen::VectorXd g = J.transpose() * r;
    bool stepped = false;
    double new_cost = cost;
    while (!stepped && lambda < 1e8) {
      Eigen::MatrixXd A = H;
      A.diagonal() += lambda * H.diagonal().cwiseMax(1e-12);
      const State candidate = plus(x, Eigen::VectorXd(A.ldlt().solve(-g)));
      eval(candidate, r_new, nullptr);
      new_cost = r_new.squaredNorm();
      stepped = new_cost < cost;
      if (stepped) x = candidate, lambda = std::max(lambda / 10, 1e-12);
      else lambda *= 10;
    }
    if (!stepped) break;
    const bool converged = cost - new_cost <= 1e-10 * cost;
    cost = new_cost;
    if (converged) break;
    eval(x, r, &J);
  }
  return x;
}

// Two unit vectors orthogonal to t (|t| = 1), a smooth function of t.
Eigen::Matrix<double, 3, 2> tangent_basis(const Vec3& t) {
  const Vec3 a = std::abs(t.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY();
  Eigen::Matrix<double, 3, 2> B;
  B.col(0) = t.cross(a).normalized();
  B.col(1) = t.cross(B.col(0));
  return B;
}

Pose rotate_left(const Pose& p, const Vec3& w) {
  Pose out = p;
  const double a = w.norm();
  if (a > 0) out.q = (Eigen::Quaterniond(Eigen::AngleAxisd(a, w / a)) * p.q).normalized();
  return out;
}

}  // namespace

Mat34 pose_matrix(const Pose& p) {
  Mat34 m;
  m << p.R(), p.t;
  return m;
}

Mat3 essential_from_pose(const Pose& p) { return skew(p.t) * p.R(); }

std::vector<Mat3> essential_5pt(std::span<const Vec2> x1, std::span<const Vec2> x2) {
  if (x1.size() < 5 || x1.size() != x2.size()) return {};
  const auto ns = null_space(epipolar_system(x1, x2), 4);
  if (!ns) return {};
  // E = x X + y Y + z Z + W, each entry a linear polynomial.
  std::array<Poly, 9> e{};
  for (int k = 0; k < 9; ++k) {
    e[k][16] = (*ns)(k, 0);
    e[k][17] = (*ns)(k, 1);
    e[k][18] = (*ns)(k, 2);
    e[k][19] = (*ns)(k, 3);
  }
  auto E = [&](int r, int c) -> const Poly& { return e[3 * r + c]; };
  // The ten cubics: det(E) = 0 and 2 E E^T E - tr(E E^T) E = 0.
  Eigen::Matrix<double, 10, 20> M;
  const Poly det = E(0, 0) * (E(1, 1) * E(2, 2) - E(1, 2) * E(2, 1)) -
                   E(0, 1) * (E(1, 0) * E(2, 2) - E(1, 2) * E(2, 0)) +
                   E(0, 2) * (E(1, 0) * E(2, 1) - E(1, 1) * E(2, 0));
  Poly EEt[3][3];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) EEt[i][j] = E(i, 0) * E(j, 0) + E(i, 1) * E(j, 1) + E(i, 2) * E(j, 2);
  const Poly trace = EEt[0][0] + EEt[1][1] + EEt[2][2];
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) {
      const Poly c =
          2.0 * (EEt[i][0] * E(0, j) + EEt[i][1] * E(1, j) + EEt[i][2] * E(2, j)) - trace * E(i, j);
      for (int m = 0; m < 20; ++m) M(3 * i + j, m) = c[m];
    }
  for (int m = 0; m < 20; ++m) M(9, m) = det[m];
  // Gauss-Jordan on the cubic monomials: cubic_r = -B_r . basis.
  Eigen::FullPivLU<Eigen::Matrix<double, 10, 10>> lu(M.leftCols<10>());
  if (!lu.isInvertible()) return {};
  const Eigen::Matrix<double, 10, 10> B = lu.solve(M.rightCols<10>());
  // Action matrix of multiplication by x on the basis x^2 xy xz y^2 yz z^2 x y z 1.
  Eigen::Matrix<double, 10, 10> A = Eigen::Matrix<double, 10, 10>::Zero();
  A.topRows<6>() = -B.topRows<6>();
  A(6, 0) = A(7, 1) = A(8, 2) = A(9, 6) = 1;
  Eigen::EigenSolver<Eigen::Matrix<double, 10, 10>> es(A);
  const Eigen::Matrix<std::complex<double>, 10, 10> vectors = es.eigenvectors();  // computed, by value
  std::vector<Mat3> out;
  for (int i = 0; i < 10; ++i) {
    const std::complex<double> lambda = es.eigenvalues()[i];
    if (std::abs(lambda.imag()) > 1e-8 * std::max(1.0, std::abs(lambda.real()))) continue;
    const auto v = vectors.col(i);
    if (std::abs(v[9]) < 1e-12) continue;
    const double x = (v[6] / v[9]).real(), y = (v[7] / v[9]).real(), z = (v[8] / v[9]).real();
    const Vec9 ev = x * ns->col(0) + y * ns->col(1) + z * ns->col(2) + ns->col(3);
    if (!ev.allFinite() || ev.norm() == 0) continue;
    out.push_back(from_row_major(ev.normalized()));
  }
  return out;
}

std::vector<Mat3> fundamental_7pt(std::span<const Vec2> p1, std::span<const Vec2> p2) {
  if (p1.size() != 7 || p2.size() != 7) return {};
  const Normalised n1 = normalise(p1), n2 = normalise(p2);
  const auto ns = null_space(epipolar_system(n1.p, n2.p), 2);
  if (!ns) return {};
  const Mat3 F1 = from_row_major(ns->col(0)), F2 = from_row_major(ns->col(1));
  std::vector<Mat3> out;
  for (double a : pencil_roots(F2, F1 - F2)) {
    const Mat3 F = n2.T.transpose() * (F2 + a * (F1 - F2)) * n1.T;
    if (F.allFinite() && F.norm() > 0) out.push_back(F.normalized());
  }
  return out;
}

std::optional<Mat3> fundamental_8pt(std::span<const Vec2> p1, std::span<const Vec2> p2) {
  if (p1.size() < 8 || p1.size() != p2.size()) return std::nullopt;
  const Normalised n1 = normalise(p1), n2 = normalise(p2);
  const auto ns = null_space(epipolar_system(n1.p, n2.p), 1);
  if (!ns) return std::nullopt;
  Eigen::JacobiSVD<Mat3> svd(from_row_major(ns->col(0)), Eigen::ComputeFullU | Eigen::ComputeFullV);
  Vec3 s = svd.singularValues();
  s[2] = 0;
  const Mat3 F = n2.T.transpose() * svd.matrixU() * s.asDiagonal() * svd.matrixV().transpose() * n1.T;
  return F.normalized();
}

std::optional<Mat3> homography_dlt(std::span<const Vec2> p1, std::span<const Vec2> p2) {
  if (p1.size() < 4 || p1.size() != p2.size()) return std::nullopt;
  const Normalised n1 = normalise(p1), n2 = normalise(p2);
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(2 * p1.size(), 9);
  for (size_t i = 0; i < p1.size(); ++i) {
    const Vec3 x = n1.p[i].homogeneous();
    const Vec2& u = n2.p[i];
    A.block<1, 3>(2 * i, 0) = -x.transpose();
    A.block<1, 3>(2 * i, 6) = u.x() * x.transpose();
    A.block<1, 3>(2 * i + 1, 3) = -x.transpose();
    A.block<1, 3>(2 * i + 1, 6) = u.y() * x.transpose();
  }
  const auto ns = null_space(A, 1);
  if (!ns) return std::nullopt;
  const Mat3 Hn = from_row_major(ns->col(0));
  // Three collinear points leave a rank-deficient H.
  if (std::abs(Hn.determinant()) < 1e-10) return std::nullopt;
  return Mat3(n2.T.inverse() * Hn * n1.T).normalized();
}

double sampson_error2(const Mat3& F, const Vec2& x1, const Vec2& x2) {
  const Vec3 a = x1.homogeneous(), b = x2.homogeneous();
  const Vec3 Fa = F * a, Ftb = F.transpose() * b;
  const double e = b.dot(Fa);
  const double d = Fa.head<2>().squaredNorm() + Ftb.head<2>().squaredNorm();
  if (d <= 0) return e == 0 ? 0 : kInf;
  return e * e / d;
}

double homography_error2(const Mat3& H, const Vec2& x1, const Vec2& x2) {
  const Vec3 p = H * x1.homogeneous();
  if (std::abs(p.z()) <= 1e-15 * p.norm()) return kInf;
  return (p.hnormalized() - x2).squaredNorm();
}

std::vector<Pose> decompose_essential(const Mat3& E) {
  Eigen::JacobiSVD<Mat3> svd(E, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 U = svd.matrixU(), V = svd.matrixV();
  if (U.determinant() < 0) U = -U;
  if (V.determinant() < 0) V = -V;
  Mat3 W;
  W << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  const Mat3 R1 = U * W * V.transpose(), R2 = U * W.transpose() * V.transpose();
  const Vec3 t = U.col(2);
  return {make_pose(R1, t), make_pose(R1, -t), make_pose(R2, t), make_pose(R2, -t)};
}

std::vector<Pose> decompose_homography(const Mat3& Hn) {
  Eigen::JacobiSVD<Mat3> svd0(Hn);
  if (!(svd0.singularValues()[1] > 0)) return {};
  // Scale to sigma_2 = 1; det > 0 keeps both cameras on the same side of the plane.
  Mat3 H = Hn / svd0.singularValues()[1];
  if (H.determinant() < 0) H = -H;
  Eigen::JacobiSVD<Mat3> svd(H, Eigen::ComputeFullV);
  const Vec3 s = svd.singularValues();
  // A rotation up to noise: the tolerance COLMAP uses on H^T H - I.
  if (s[0] * s[0] - s[2] * s[2] < 1e-3) return {make_pose(nearest_rotation(H), Vec3::Zero())};
  const Mat3 V = svd.matrixV();
  const Vec3 v1 = V.col(0), v2 = V.col(1), v3 = V.col(2);
  const double s1 = s[0] * s[0], s3 = s[2] * s[2];
  const double a = std::sqrt(std::max(0.0, 1 - s3)), b = std::sqrt(std::max(0.0, s1 - 1)),
               c = std::sqrt(s1 - s3);
  std::vector<Pose> out;
  for (const Vec3& u : {Vec3((a * v1 + b * v3) / c), Vec3((a * v1 - b * v3) / c)}) {
    Mat3 U, W;
    U << v2, u, v2.cross(u);
    W << H * v2, H * u, (H * v2).cross(H * u);
    const Mat3 R = nearest_rotation(W * U.transpose());
    const Vec3 n = v2.cross(u), t = (H - R) * n;
    out.push_back(make_pose(R, t));
    out.push_back(make_pose(R, -t));
  }
  return out;
}

Mat3 rotation_between(std::span<const Vec2> x1, std::span<const Vec2> x2) {
  Mat3 M = Mat3::Zero();
  for (size_t i = 0; i < x1.size(); ++i)
    M += x2[i].homogeneous().normalized() * x1[i].homogeneous().normalized().transpose();
  return nearest_rotation(M);
}

std::optional<Pose> choose_by_cheirality(const std::vector<Pose>& candidates, std::span<const Vec2> x1,
                                         std::span<const Vec2> x2, std::vector<Vec3>* points) {
  if (points) points->clear();
  if (candidates.size() == 1 && candidates[0].t.squaredNorm() == 0) return candidates[0];
  std::optional<Pose> best;
  size_t best_count = 0;
  std::vector<Vec3> pts;
  for (const Pose& p : candidates) {
    const double max_depth = 1000 * p.t.norm();
    const Mat34 P2 = pose_matrix(p);
    pts.clear();
    for (size_t i = 0; i < x1.size(); ++i) {
      const auto X = triangulate_pair(P2, x1[i], x2[i]);
      if (!X) continue;
      const double z1 = X->z(), z2 = p.apply(*X).z();
      if (z1 > 1e-12 && z2 > 1e-12 && z1 < max_depth && z2 < max_depth) pts.push_back(*X);
    }
    if (pts.size() > best_count) {
      best_count = pts.size();
      best = p;
      if (points) *points = pts;
    }
  }
  return best;
}

std::optional<Vec3> triangulate(std::span<const Mat34> poses, std::span<const Vec2> x) {
  if (poses.size() < 2 || poses.size() != x.size()) return std::nullopt;
  Eigen::Matrix4d AtA = Eigen::Matrix4d::Zero();
  for (size_t i = 0; i < poses.size(); ++i) add_dlt_view(AtA, poses[i], x[i]);
  return solve_dlt(AtA);
}

double triangulation_angle(const Vec3& c1, const Vec3& c2, const Vec3& X) {
  const Vec3 a = X - c1, b = X - c2;
  return std::atan2(a.cross(b).norm(), a.dot(b));
}

bool check_triangulation(const Vec3& X, std::span<const Mat34> poses, double min_angle) {
  std::vector<Vec3> centres;
  for (const Mat34& P : poses) {
    if (!((P * X.homogeneous()).z() > 1e-12)) return false;
    centres.push_back(-P.leftCols<3>().transpose() * P.col(3));
  }
  for (size_t i = 0; i < centres.size(); ++i)
    for (size_t j = i + 1; j < centres.size(); ++j)
      if (triangulation_angle(centres[i], centres[j], X) >= min_angle) return true;
  return false;
}

std::vector<Pose> p3p(std::span<const Vec3> bearings, std::span<const Vec3> world) {
  if (bearings.size() != 3 || world.size() != 3) return {};
  const Vec3 y1 = bearings[0].normalized(), y2 = bearings[1].normalized(), y3 = bearings[2].normalized();
  const Vec3 d12 = world[0] - world[1], d13 = world[0] - world[2], d23 = world[1] - world[2];
  const Vec3 n = d12.cross(d13);
  if (!(n.norm() > 1e-10 * d12.norm() * d13.norm())) return {};  // collinear world points
  // |l_i y_i - l_j y_j|^2 = a_ij  <=>  l_i^2 + l_j^2 + b_ij l_i l_j = a_ij.
  const double b12 = -2 * y1.dot(y2), b13 = -2 * y1.dot(y3), b23 = -2 * y2.dot(y3);
  const double a12 = d12.squaredNorm(), a13 = d13.squaredNorm(), a23 = d23.squaredNorm();
  Mat3 M12, M13, M23;
  M12 << 1, b12 / 2, 0, b12 / 2, 1, 0, 0, 0, 0;
  M13 << 1, 0, b13 / 2, 0, 0, 0, b13 / 2, 0, 1;
  M23 << 0, 0, 0, 0, 1, b23 / 2, 0, b23 / 2, 1;
  // Two homogeneous quadrics through the solutions; a degenerate member of
  // their pencil D1 + g D2 factors into two planes through the origin.
  const Mat3 D1 = M12 * a23 - M23 * a12, D2 = M13 * a23 - M23 * a13;
  std::vector<Eigen::Vector3d> lambdas;
  for (double g : pencil_roots(D1, D2)) {
    Eigen::SelfAdjointEigenSolver<Mat3> es(D1 + g * D2);
    const Vec3 ev = es.eigenvalues();
    if (!(ev[0] < 0 && ev[2] > 0)) continue;  // a definite pencil member has no real planes
    const double s = std::sqrt(-ev[0] / ev[2]);
    for (double sign : {1.0, -1.0}) {
      // Plane n . l = 0 with n = e2 - sign s e0, solved for l1 = w0 l2 + w1 l3.
      const Vec3 pn = es.eigenvectors().col(2) - sign * s * es.eigenvectors().col(0);
      if (std::abs(pn[0]) < 1e-12 * pn.norm()) continue;
      const double w0 = -pn[1] / pn[0], w1 = -pn[2] / pn[0];
      // a13 * eq12 - a12 * eq13 = 0 as a quadratic in tau = l3 / l2.
      const double q2 = (a13 - a12) * w1 * w1 - a12 * b13 * w1 - a12;
      const double q1 = 2 * w0 * w1 * (a13 - a12) + a13 * b12 * w1 - a12 * b13 * w0;
      const double q0 = (a13 - a12) * w0 * w0 + a13 * b12 * w0 + a13;
      for (double tau : real_roots({q2, q1, q0})) {
        if (tau <= 0) continue;
        const double l2 = std::sqrt(a23 / (tau * (tau + b23) + 1)), l3 = tau * l2, l1 = w0 * l2 + w1 * l3;
        if (l1 > 0 && std::isfinite(l2)) lambdas.emplace_back(l1, l2, l3);
      }
    }
    break;
  }
  std::vector<Pose> out;
  Mat3 X;
  X << d12, d13, n;
  const Mat3 Xinv = X.inverse();
  for (Eigen::Vector3d l : lambdas) {
    // Newton steps on the three distance equations.
    for (int it = 0; it < 5; ++it) {
      const Vec3 r(l[0] * l[0] + l[1] * l[1] + b12 * l[0] * l[1] - a12,
                   l[0] * l[0] + l[2] * l[2] + b13 * l[0] * l[2] - a13,
                   l[1] * l[1] + l[2] * l[2] + b23 * l[1] * l[2] - a23);
      if (r.lpNorm<1>() < 1e-14 * (a12 + a13 + a23)) break;
      Mat3 J;
      J << 2 * l[0] + b12 * l[1], 2 * l[1] + b12 * l[0], 0, 2 * l[0] + b13 * l[2], 0, 2 * l[2] + b13 * l[0],
          0, 2 * l[1] + b23 * l[2], 2 * l[2] + b23 * l[1];
      const Vec3 step = J.partialPivLu().solve(r);
      if (!step.allFinite()) break;
      l -= step;
    }
    const Vec3 P1 = l[0] * y1, P2 = l[1] * y2, P3 = l[2] * y3;
    Mat3 Y;
    Y << P1 - P2, P1 - P3, (P1 - P2).cross(P1 - P3);
    const Mat3 R = nearest_rotation(Y * Xinv);
    if (R.allFinite()) out.push_back(make_pose(R, P1 - R * world[0]));
  }
  return out;
}

Pose refine_absolute_pose(const Pose& init, std::span<const Vec2> xn, std::span<const Vec3> world,
                          int max_iterations) {
  if (xn.size() < 3 || xn.size() != world.size()) return init;
  auto eval = [&](const Pose& p, Eigen::VectorXd& r, Eigen::MatrixXd* J) {
    r.resize(2 * xn.size());
    if (J) J->resize(2 * xn.size(), 6);
    for (size_t i = 0; i < xn.size(); ++i) {
      const Vec3 RX = p.q * world[i], Xc = RX + p.t;
      const double iz = 1 / Xc.z();
      r.segment<2>(2 * i) = Xc.head<2>() * iz - xn[i];
      if (!J) continue;
      Eigen::Matrix<double, 2, 3> dproj;
      dproj << iz, 0, -Xc.x() * iz * iz, 0, iz, -Xc.y() * iz * iz;
      J->block<2, 3>(2 * i, 0) = -dproj * skew(RX);  // left angle-axis perturbation
      J->block<2, 3>(2 * i, 3) = dproj;
    }
  };
  auto plus = [](const Pose& p, const Eigen::VectorXd& d) {
    Pose out = rotate_left(p, d.head<3>());
    out.t = p.t + d.tail<3>();
    return out;
  };
  return levenberg_marquardt(init, eval, plus, max_iterations);
}

Pose refine_relative_pose(const Pose& init, std::span<const Vec2> x1, std::span<const Vec2> x2,
                          int max_iterations) {
  if (x1.size() < 5 || x1.size() != x2.size() || init.t.norm() == 0) return init;
  Pose start = init;
  start.t.normalize();
  auto eval = [&](const Pose& p, Eigen::VectorXd& r, Eigen::MatrixXd* J) {
    const Mat3 R = p.R(), E = skew(p.t) * R;
    const auto B = tangent_basis(p.t);
    std::array<Mat3, 5> dE;  // dE / d(angle-axis, tangent step)
    for (int k = 0; k < 3; ++k) dE[k] = skew(p.t) * skew(Vec3::Unit(k)) * R;
    for (int k = 0; k < 2; ++k) dE[3 + k] = skew(B.col(k)) * R;
    r.resize(x1.size());
    if (J) J->resize(x1.size(), 5);
    for (size_t i = 0; i < x1.size(); ++i) {
      const Vec3 a = x1[i].homogeneous(), b = x2[i].homogeneous();
      const Vec3 Ea = E * a, Etb = E.transpose() * b;
      const double e = b.dot(Ea);
      const double D = std::max(Ea.head<2>().squaredNorm() + Etb.head<2>().squaredNorm(), 1e-30);
      const double sd = std::sqrt(D);
      r[i] = e / sd;  // signed Sampson distance
      if (!J) continue;
      // d r / d E = b a^T / sqrt(D) - e / (2 D^1.5) dD/dE.
      Mat3 dD = Mat3::Zero();
      for (int k = 0; k < 2; ++k) dD.row(k) += 2 * Ea[k] * a.transpose(), dD.col(k) += 2 * Etb[k] * b;
      const Mat3 G = b * a.transpose() / sd - e / (2 * D * sd) * dD;
      for (int k = 0; k < 5; ++k) (*J)(i, k) = G.cwiseProduct(dE[k]).sum();
    }
  };
  auto plus = [](const Pose& p, const Eigen::VectorXd& d) {
    Pose out = rotate_left(p, d.head<3>());
    out.t = (p.t + tangent_basis(p.t) * d.tail<2>()).normalized();
    return out;
  };
  return levenberg_marquardt(start, eval, plus, max_iterations);
}

}  // namespace px::sfm
