// NDT: see registration.h for how this follows and departs from PCL.
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include "core/error.h"
#include "core/parallel.h"
#include "points/registration.h"
#include "points/se3.h"

namespace px::points {
namespace {

struct Cell {
  Eigen::Vector3d mean;
  Eigen::Matrix3d icov;
};

struct KeyHash {
  size_t operator()(const Eigen::Vector3i& k) const {
    return size_t(k.x()) * 73856093u ^ size_t(k.y()) * 19349669u ^ size_t(k.z()) * 83492791u;
  }
};
struct KeyEq {
  bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
};
using Grid = std::unordered_map<Eigen::Vector3i, Cell, KeyHash, KeyEq>;

Eigen::Vector3i key_of(const Eigen::Vector3d& p, double res) { return (p / res).array().floor().cast<int>(); }

Grid build(const std::vector<Eigen::Vector3d>& pts, double res) {
  struct S {
    Eigen::Vector3d s = Eigen::Vector3d::Zero(), ref;
    Eigen::Matrix3d ss = Eigen::Matrix3d::Zero();
    int n = 0;
  };
  std::unordered_map<Eigen::Vector3i, S, KeyHash, KeyEq> acc;
  for (auto& p : pts) {
    auto& a = acc[key_of(p, res)];
    if (a.n == 0) a.ref = p;
    Eigen::Vector3d d = p - a.ref;
    a.s += d, a.ss += d * d.transpose(), a.n++;
  }
  Grid g;
  for (auto& [k, a] : acc) {
    if (a.n < 6) continue;  // PCL's min_points_per_voxel
    Eigen::Vector3d m = a.s / a.n;
    Eigen::Matrix3d C = (a.ss - a.n * m * m.transpose()) / (a.n - 1);
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
    Eigen::Vector3d ev = es.eigenvalues();
    if (!(ev[2] > 0)) continue;
    for (int i = 0; i < 2; ++i) ev[i] = std::max(ev[i], 0.01 * ev[2]);
    Cell c;
    c.mean = a.ref + m;
    c.icov = es.eigenvectors() * ev.cwiseInverse().asDiagonal() * es.eigenvectors().transpose();
    g.emplace(k, c);
  }
  return g;
}

using detail::skew;

// Trial step of More & Thuente (1994), section 4, from the best point so
// far (al, fl, gl), the other interval end (au, fu, gu) and the last trial
// (at, ft, gt): cubic, quadratic and secant steps picked by the paper's four
// cases. Until a minimum is bracketed, cases 3 and 4 extrapolate (at most
// 4x the last move, as MINPACK's dcstep).
double mt_trial(double al, double fl, double gl, double au, double fu, double gu, double at, double ft,
                double gt, bool& bracketed) {
  // Minimiser of the cubic through (a0, f0, g0) and (a1, f1, g1).
  auto cubic = [](double a0, double f0, double g0, double a1, double f1, double g1) {
    double z = 3 * (f1 - f0) / (a1 - a0) - g0 - g1, w = std::sqrt(std::max(0.0, z * z - g0 * g1));
    return a0 + (a1 - a0) * (w - g0 - z) / (g1 - g0 + 2 * w);
  };
  double ac = cubic(al, fl, gl, at, ft, gt);
  double as = al - (al - at) / (gl - gt) * gl;  // secant on the derivatives
  double far = at + 4 * (at - al);
  if (ft > fl) {  // case 1: higher value, the minimum lies between al and at
    bracketed = true;
    double aq = al - 0.5 * (al - at) * gl / (gl - (fl - ft) / (al - at));
    return std::abs(ac - al) < std::abs(aq - al) ? ac : 0.5 * (aq + ac);
  }
  if (gt * gl < 0) {  // case 2: the derivative changed sign
    bracketed = true;
    return std::abs(ac - at) >= std::abs(as - at) ? ac : as;
  }
  if (std::abs(gt) <= std::abs(gl)) {  // case 3: the derivative shrinks
    if (!bracketed) return far;
    double an = std::abs(ac - at) < std::abs(as - at) ? ac : as;
    return at > al ? std::min(at + 0.66 * (au - at), an) : std::max(at + 0.66 * (au - at), an);
  }
  return bracketed ? cubic(au, fu, gu, at, ft, gt) : far;  // case 4
}

// The paper's interval update with trial (at, ft, gt); true when the
// interval has collapsed (gt == 0 at the best point).
bool mt_update(double& al, double& fl, double& gl, double& au, double& fu, double& gu, double at, double ft,
               double gt) {
  if (ft > fl) {
    au = at, fu = ft, gu = gt;
  } else if (gt * (al - at) > 0) {
    al = at, fl = ft, gl = gt;
  } else if (gt * (al - at) < 0) {
    au = al, fu = fl, gu = gl;
    al = at, fl = ft, gl = gt;
  } else {
    return true;
  }
  return false;
}

// Line search for phi(a) = (value, derivative) along dir, with PCL NDT's
// settings: sufficient decrease mu = 1e-4, curvature nu = 0.9, at most 10
// trials after the first, steps clamped to [a_min, a_max]. Until a trial
// has psi <= 0 and psi' >= 0, the interval works on psi(a) = phi(a) -
// phi(0) - mu phi'(0) a. A non-descent dir is reversed (as PCL). Returns
// the step.
template <class Phi>
double more_thuente(Phi&& phi, Vector6d& dir, double f0, double g0, double a_init, double a_max,
                    double a_min) {
  if (g0 == 0) return 0;
  if (g0 > 0) dir = -dir, g0 = -g0;
  const double mu = 1e-4, nu = 0.9;
  double al = 0, au = 0, fl = 0, gl = (1 - mu) * g0, fu = 0, gu = gl;  // psi, psi' at 0
  bool open = true, bracketed = false, collapsed = false;
  double at = std::clamp(a_init, a_min, a_max), gt = 0;
  double ft = phi(at, dir, gt);
  double psi = ft - f0 - mu * g0 * at, dpsi = gt - mu * g0;
  for (int k = 0; k < 10 && !collapsed && !(psi <= 0 && gt <= -nu * g0); ++k) {
    if (open && psi <= 0 && dpsi >= 0) {
      // From now on phi itself: turn the stored psi values into phi values.
      open = false;
      fl += f0 + mu * g0 * al, gl += mu * g0;
      fu += f0 + mu * g0 * au, gu += mu * g0;
    }
    double fv = open ? psi : ft, gv = open ? dpsi : gt;
    double next = mt_trial(al, fl, gl, au, fu, gu, at, fv, gv, bracketed);
    collapsed = mt_update(al, fl, gl, au, fu, gu, at, fv, gv);
    next = std::clamp(next, a_min, a_max);
    if (!std::isfinite(next) || next == at) break;
    at = next;
    ft = phi(at, dir, gt);
    psi = ft - f0 - mu * g0 * at, dpsi = gt - mu * g0;
  }
  return at;
}

}  // namespace

void NdtOptions::check() const {
  check_option(resolution > 0, "resolution", "must be positive");
  check_option(max_iterations >= 0, "max_iterations", "must be non-negative");
  check_option(step_size > 0, "step_size", "must be positive");
  check_option(transformation_epsilon >= 0, "transformation_epsilon", "must be non-negative");
  check_option(outlier_ratio > 0 && outlier_ratio < 1, "outlier_ratio", "must be in (0, 1)");
}

RegistrationResult ndt(const io::PointCloud& src, const io::PointCloud& tgt, const Eigen::Matrix4d& init,
                       const NdtOptions& o) {
  o.check();
  if (src.empty() || tgt.empty()) throw Error("ndt: source and target must not be empty");
  Grid grid = build(tgt.positions, o.resolution);
  if (grid.empty()) throw Error("ndt: no target voxel holds 6 points; use a larger resolution");
  // PCL's mixture constants.
  double c1 = 10 * (1 - o.outlier_ratio), c2 = o.outlier_ratio / std::pow(o.resolution, 3);
  double d3 = -std::log(c2);
  double d1 = -std::log(c1 + c2) - d3;
  double d2 = -2 * std::log((-std::log(c1 * std::exp(-0.5) + c2) - d3) / d1);
  static const Eigen::Vector3i nb7[7] = {{0, 0, 0},  {1, 0, 0}, {-1, 0, 0}, {0, 1, 0},
                                         {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const auto& P = src.positions;

  // Score to minimise (PCL's score negated: d1 < 0), its gradient and full
  // Hessian w.r.t. a left perturbation (w, v): y -> R(w) y + v. The Hessian
  // keeps PCL's second-order point term: d2y/dw_i dw_j dotted with A x is
  // the block (y a^T + a y^T) / 2 - (a . y) I, a = A x.
  auto evaluate = [&](const Eigen::Matrix4d& T, Vector6d* g, Matrix6d* H) {
    int nc = chunk_count(P.size(), 256);
    std::vector<double> f(size_t(nc), 0.0);
    std::vector<Vector6d> gs(size_t(nc), Vector6d::Zero());
    std::vector<Matrix6d> hs(size_t(nc), Matrix6d::Zero());
    Eigen::Matrix3d R = T.block<3, 3>(0, 0);
    Eigen::Vector3d t = T.block<3, 1>(0, 3);
    parallel_chunks(
        P.size(),
        [&](size_t b, size_t e, int c) {
          for (size_t i = b; i < e; ++i) {
            Eigen::Vector3d y = R * P[i] + t;
            Eigen::Vector3i k = key_of(y, o.resolution);
            for (auto& dk : nb7) {
              auto it = grid.find(k + dk);
              if (it == grid.end()) continue;
              Eigen::Vector3d x = y - it->second.mean;
              const Eigen::Matrix3d& A = it->second.icov;
              Eigen::Vector3d Ax = A * x;
              double q = x.dot(Ax);
              double ex = std::exp(-0.5 * d2 * q);
              if (!(ex > 0) || !std::isfinite(ex)) continue;
              f[size_t(c)] += d1 * ex;
              if (!g) continue;
              Eigen::Matrix<double, 3, 6> J;
              J.block<3, 3>(0, 0) = -skew(y);
              J.block<3, 3>(0, 3).setIdentity();
              Vector6d gi = J.transpose() * Ax;
              double s = -d1 * d2 * ex;  // > 0
              gs[size_t(c)] += s * gi;
              if (!H) continue;
              Matrix6d Hi = J.transpose() * A * J - d2 * gi * gi.transpose();
              Hi.block<3, 3>(0, 0) +=
                  0.5 * (y * Ax.transpose() + Ax * y.transpose()) - Ax.dot(y) * Eigen::Matrix3d::Identity();
              hs[size_t(c)] += s * Hi;
            }
          }
        },
        256);
    double F = 0;
    for (int c = 0; c < nc; ++c) {
      F += f[size_t(c)];
      if (g) *g += gs[size_t(c)];
      if (H) *H += hs[size_t(c)];
    }
    return F;
  };

  RegistrationResult r;
  r.T = init;
  for (int it = 0; it < o.max_iterations; ++it) {
    Vector6d g = Vector6d::Zero();
    Matrix6d H = Matrix6d::Zero();
    double F = evaluate(r.T, &g, &H);
    // PCL: the Newton step (SVD solve, so an indefinite Hessian still gives
    // a direction), normalised; its length starts the line search.
    Vector6d d = Eigen::JacobiSVD<Matrix6d>(H, Eigen::ComputeFullU | Eigen::ComputeFullV).solve(-g);
    double len = d.norm();
    r.iterations = it + 1;
    if (!(len > 0) || !d.allFinite()) {
      r.converged = true;
      break;
    }
    d /= len;
    // Along T(a) = exp(a d) T, dphi/da is the gradient at T(a) dotted with
    // (w, v - a w x v): the translation of T(a) is rotated by the perturbation.
    auto phi = [&](double a, const Vector6d& dir, double& dphi) {
      Vector6d ga = Vector6d::Zero();
      double fa = evaluate(detail::se3_exp(a * dir) * r.T, &ga, nullptr);
      Vector6d da = dir;
      da.tail<3>() -= a * dir.head<3>().cross(dir.tail<3>());
      dphi = ga.dot(da);
      return fa;
    };
    double a = more_thuente(phi, d, F, g.dot(d), len, o.step_size, o.transformation_epsilon / 2);
    r.T = detail::se3_exp(a * d) * r.T;
    if (it > 0 && a < o.transformation_epsilon) {
      r.converged = true;
      break;
    }
  }
  KdTree tree(tgt.positions);
  RegistrationResult e = evaluate_registration(P, tree, r.T, o.resolution);
  r.fitness = e.fitness, r.inlier_rmse = e.inlier_rmse, r.correspondences = e.correspondences;
  return r;
}

}  // namespace px::points
