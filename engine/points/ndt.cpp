// NDT: see registration.h for how this follows and departs from PCL.
#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include <cmath>
#include <unordered_map>

#include "core/error.h"
#include "points/parallel.h"
#include "points/registration.h"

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

Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0, -v.z(), v.y(), v.z(), 0, -v.x(), -v.y(), v.x(), 0;
  return m;
}

Eigen::Matrix4d exp_se3(const Vector6d& x) {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  double th = x.head<3>().norm();
  if (th > 1e-12) T.block<3, 3>(0, 0) = Eigen::AngleAxisd(th, x.head<3>() / th).toRotationMatrix();
  T.block<3, 1>(0, 3) = x.tail<3>();
  return T;
}

}  // namespace

void NdtOptions::check() const {
  check_option(resolution > 0, "resolution", "must be positive");
  check_option(max_iterations >= 0, "max_iterations", "must be non-negative");
  check_option(step_size > 0, "step_size", "must be positive");
  check_option(outlier_ratio > 0 && outlier_ratio < 1, "outlier_ratio", "must be in (0, 1)");
}

RegistrationResult ndt(const io::PointCloud& src, const io::PointCloud& tgt, const Eigen::Matrix4d& init, const NdtOptions& o) {
  o.check();
  if (src.empty() || tgt.empty()) throw Error("ndt: source and target must not be empty");
  Grid grid = build(tgt.positions, o.resolution);
  if (grid.empty()) throw Error("ndt: no target voxel holds 6 points; use a larger resolution");
  // PCL's mixture constants.
  double c1 = 10 * (1 - o.outlier_ratio), c2 = o.outlier_ratio / std::pow(o.resolution, 3);
  double d3 = -std::log(c2);
  double d1 = -std::log(c1 + c2) - d3;
  double d2 = -2 * std::log((-std::log(c1 * std::exp(-0.5) + c2) - d3) / d1);
  static const Eigen::Vector3i nb7[7] = {{0, 0, 0}, {1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const auto& P = src.positions;

  // Score (to minimise: d1 < 0) and optionally gradient / Hessian w.r.t. a left se(3) perturbation.
  auto evaluate = [&](const Eigen::Matrix4d& T, Vector6d* g, Matrix6d* H, Matrix6d* Hgn) {
    int nc = chunk_count(P.size(), 256);
    std::vector<double> f(size_t(nc), 0.0);
    std::vector<Vector6d> gs(size_t(nc), Vector6d::Zero());
    std::vector<Matrix6d> hs(size_t(nc), Matrix6d::Zero()), hg(size_t(nc), Matrix6d::Zero());
    Eigen::Matrix3d R = T.block<3, 3>(0, 0);
    Eigen::Vector3d t = T.block<3, 1>(0, 3);
    parallel_chunks(P.size(), [&](size_t b, size_t e, int c) {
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
          Matrix6d JAJ = J.transpose() * A * J;
          hs[size_t(c)] += s * (JAJ - d2 * gi * gi.transpose());
          hg[size_t(c)] += s * JAJ;
        }
      }
    }, 256);
    double F = 0;
    for (int c = 0; c < nc; ++c) {
      F += f[size_t(c)];
      if (g) *g += gs[size_t(c)], *H += hs[size_t(c)], *Hgn += hg[size_t(c)];
    }
    return F;
  };

  RegistrationResult r;
  r.T = init;
  for (int it = 0; it < o.max_iterations; ++it) {
    Vector6d g = Vector6d::Zero();
    Matrix6d H = Matrix6d::Zero(), Hgn = Matrix6d::Zero();
    double F = evaluate(r.T, &g, &H, &Hgn);
    // Newton direction when the Hessian is positive definite, else the
    // always-positive Gauss-Newton part.
    Vector6d d;
    Eigen::LLT<Matrix6d> llt(H);
    if (llt.info() == Eigen::Success) d = -llt.solve(g);
    if (llt.info() != Eigen::Success || !d.allFinite() || d.dot(g) >= 0) {
      Eigen::LDLT<Matrix6d> ldlt(Hgn + 1e-9 * Matrix6d::Identity());
      d = -ldlt.solve(g);
    }
    if (!d.allFinite() || d.norm() == 0) break;
    double len = d.norm();
    if (len > o.step_size) d *= o.step_size / len;
    // Backtracking (Armijo) line search.
    double a = 1;
    Eigen::Matrix4d Tn = r.T;
    bool moved = false;
    for (int ls = 0; ls < 10; ++ls, a *= 0.5) {
      Tn = exp_se3(a * d) * r.T;
      if (evaluate(Tn, nullptr, nullptr, nullptr) <= F + 1e-4 * a * g.dot(d)) {
        moved = true;
        break;
      }
    }
    r.iterations = it + 1;
    if (!moved) {
      r.converged = true;
      break;
    }
    r.T = Tn;
    if ((a * d).norm() < o.transformation_epsilon) {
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
