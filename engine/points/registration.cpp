#include "points/registration.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <cmath>
#include <fstream>
#include <sstream>
#include <unordered_map>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/parallel.h"
#include "points/se3.h"

namespace px::points {
namespace {

using detail::se3_exp;
using detail::skew;

// Per-chunk accumulators of one linearisation pass.
struct Acc {
  Matrix6d H = Matrix6d::Zero();
  Vector6d b = Vector6d::Zero();
  double err2 = 0;  // sum of squared correspondence distances
  size_t n = 0;
  // point-to-point (weighted Kabsch) sums, relative to a reference point
  double w = 0;
  Eigen::Vector3d sp = Eigen::Vector3d::Zero(), sq = Eigen::Vector3d::Zero();
  Eigen::Matrix3d spq = Eigen::Matrix3d::Zero();
  void add(const Acc& o) {
    H += o.H, b += o.b, err2 += o.err2, n += o.n, w += o.w, sp += o.sp, sq += o.sq, spq += o.spq;
  }
};

// Runs f(i, x = T*src[i], j, d2) for each source point with a target
// neighbour within max_dist, chunked over threads, and sums the accumulators.
template <class F>
Acc linearise(const std::vector<Eigen::Vector3d>& src, const KdTree& tgt, const Eigen::Matrix4d& T,
              double max_dist, F&& f) {
  int nc = chunk_count(src.size(), 256);
  std::vector<Acc> acc(static_cast<size_t>(nc));
  Eigen::Matrix3d R = T.block<3, 3>(0, 0);
  Eigen::Vector3d t = T.block<3, 1>(0, 3);
  parallel_chunks(
      src.size(),
      [&](size_t b, size_t e, int c) {
        Acc& a = acc[size_t(c)];
        for (size_t i = b; i < e; ++i) {
          Eigen::Vector3d x = R * src[i] + t;
          uint32_t j;
          double d2;
          if (!tgt.nearest(x, j, d2, max_dist)) continue;
          a.err2 += d2;
          a.n++;
          f(a, i, x, j, d2);
        }
      },
      256);
  for (int c = 1; c < nc; ++c) acc[0].add(acc[size_t(c)]);
  return acc[0];
}

void fill_result(RegistrationResult& r, const Acc& a, size_t n_src) {
  r.correspondences = a.n;
  r.fitness = n_src ? double(a.n) / double(n_src) : 0;
  r.inlier_rmse = a.n ? std::sqrt(a.err2 / double(a.n)) : 0;
}

// The Open3D loop: score T, update, rescore, stop on small changes.
template <class Step>
RegistrationResult iterate(const std::vector<Eigen::Vector3d>& src, const Eigen::Matrix4d& init,
                           const IcpOptions& o, Step&& step) {
  RegistrationResult r;
  r.T = init;
  auto a = step(r.T);
  fill_result(r, a, src.size());
  for (int it = 0; it < o.max_iterations; ++it) {
    if (a.n < 3) break;
    Eigen::Matrix4d T = r.T;
    if (!a.solve(T)) break;
    RegistrationResult prev = r;
    r.T = T;
    a = step(r.T);
    fill_result(r, a, src.size());
    r.iterations = it + 1;
    if (std::abs(prev.fitness - r.fitness) < o.relative_fitness &&
        std::abs(prev.inlier_rmse - r.inlier_rmse) < o.relative_rmse) {
      r.converged = true;
      break;
    }
  }
  return r;
}

}  // namespace

double RobustKernel::weight(double r) const {
  double a = std::abs(r);
  switch (kind) {
    case huber:
      return a <= k ? 1.0 : k / a;
    case cauchy:
      return 1.0 / (1.0 + (r / k) * (r / k));
    case tukey:
      return a <= k ? std::pow(1.0 - (r / k) * (r / k), 2) : 0.0;
    default:
      return 1.0;
  }
}

RobustKernel RobustKernel::parse(const std::string& s) {
  RobustKernel k;
  std::string name = s.substr(0, s.find(':'));
  if (s.find(':') != std::string::npos) {
    try {
      k.k = std::stod(s.substr(s.find(':') + 1));
    } catch (...) {
      throw Error("invalid option --kernel: bad parameter in '" + s + "'");
    }
  }
  if (name == "none" || name.empty()) k.kind = none;
  else if (name == "huber") k.kind = huber;
  else if (name == "cauchy") k.kind = cauchy;
  else if (name == "tukey") k.kind = tukey;
  else throw Error("invalid option --kernel: '" + name + "' is not none, huber, cauchy or tukey");
  check_option(k.k > 0, "--kernel", "parameter must be positive");
  return k;
}

void IcpOptions::check() const {
  check_option(max_dist > 0, "max_dist", "must be positive");
  check_option(max_iterations >= 0, "max_iterations", "must be non-negative");
  check_option(cov_neighbours >= 3, "cov_neighbours", "must be at least 3");
  check_option(cov_epsilon > 0 && cov_epsilon <= 1, "cov_epsilon", "must be in (0, 1]");
}

RegistrationResult evaluate_registration(const std::vector<Eigen::Vector3d>& src, const KdTree& tgt,
                                         const Eigen::Matrix4d& T, double max_dist) {
  Acc a = linearise(src, tgt, T, max_dist, [](Acc&, size_t, const Eigen::Vector3d&, uint32_t, double) {});
  RegistrationResult r;
  r.T = T;
  fill_result(r, a, src.size());
  return r;
}

namespace {
// Adds the step solve to Acc for the three ICP variants via a small wrapper.
struct Solver : Acc {
  enum Mode { p2p, gauss_newton_left, gauss_newton_right } mode = p2p;
  Eigen::Vector3d ref = Eigen::Vector3d::Zero();
  bool solve(Eigen::Matrix4d& T) const {
    if (mode == p2p) {
      if (w <= 0) return false;
      Eigen::Vector3d mp = sp / w, mq = sq / w;
      Eigen::Matrix3d S = spq / w - mp * mq.transpose();
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
      Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
      if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;
      Eigen::Matrix3d R = svd.matrixV() * D * svd.matrixU().transpose();
      Eigen::Matrix4d U = Eigen::Matrix4d::Identity();
      U.block<3, 3>(0, 0) = R;
      U.block<3, 1>(0, 3) = (mq + ref) - R * (mp + ref);
      T = U * T;
      return true;
    }
    Eigen::LDLT<Matrix6d> ldlt(H);
    if (ldlt.info() != Eigen::Success) return false;
    Vector6d d = ldlt.solve(-b);
    if (!d.allFinite()) return false;
    T = mode == gauss_newton_left ? Eigen::Matrix4d(se3_exp(d) * T) : Eigen::Matrix4d(T * se3_exp(d));
    return true;
  }
};

template <class F>
Solver run_pass(Solver::Mode mode, const Eigen::Vector3d& ref, const std::vector<Eigen::Vector3d>& src,
                const KdTree& tgt, const Eigen::Matrix4d& T, double max_dist, F&& f) {
  Solver s;
  static_cast<Acc&>(s) = linearise(src, tgt, T, max_dist, f);
  s.mode = mode;
  s.ref = ref;
  return s;
}

void need_points(const io::PointCloud& src, const io::PointCloud& tgt) {
  if (src.empty()) throw Error("registration: the source cloud is empty");
  if (tgt.empty()) throw Error("registration: the target cloud is empty");
}
}  // namespace

RegistrationResult icp_point_to_point(const io::PointCloud& src, const io::PointCloud& tgt,
                                      const Eigen::Matrix4d& init, const IcpOptions& o) {
  o.check();
  need_points(src, tgt);
  KdTree tree(tgt.positions);
  auto [lo, hi] = tgt.bounds();
  Eigen::Vector3d ref = 0.5 * (lo + hi);
  const auto& q = tgt.positions;
  return iterate(src.positions, init, o, [&](const Eigen::Matrix4d& T) {
    return run_pass(Solver::p2p, ref, src.positions, tree, T, o.max_dist,
                    [&](Acc& a, size_t, const Eigen::Vector3d& x, uint32_t j, double d2) {
                      double w = o.kernel.weight(std::sqrt(d2));
                      Eigen::Vector3d p = x - ref, y = q[j] - ref;
                      a.w += w, a.sp += w * p, a.sq += w * y, a.spq += w * p * y.transpose();
                    });
  });
}

RegistrationResult icp_point_to_plane(const io::PointCloud& src, const io::PointCloud& tgt,
                                      const Eigen::Matrix4d& init, const IcpOptions& o) {
  o.check();
  need_points(src, tgt);
  if (!tgt.has_normals())
    throw Error("point-to-plane ICP: the target cloud has no normals (estimate them first)");
  KdTree tree(tgt.positions);
  const auto& q = tgt.positions;
  return iterate(src.positions, init, o, [&](const Eigen::Matrix4d& T) {
    return run_pass(Solver::gauss_newton_left, Eigen::Vector3d::Zero(), src.positions, tree, T, o.max_dist,
                    [&](Acc& a, size_t, const Eigen::Vector3d& x, uint32_t j, double) {
                      Eigen::Vector3d n = tgt.normals[j].cast<double>();
                      double r = (x - q[j]).dot(n);
                      double w = o.kernel.weight(r);
                      Vector6d J;
                      J << x.cross(n), n;
                      a.H.noalias() += w * J * J.transpose();
                      a.b.noalias() += w * r * J;
                    });
  });
}

std::vector<Eigen::Matrix3d> estimate_covariances(const std::vector<Eigen::Vector3d>& pts, const KdTree& tree,
                                                  int k, double eps) {
  std::vector<Eigen::Matrix3d> cov(pts.size());
  parallel_chunks(
      pts.size(),
      [&](size_t b, size_t e, int) {
        std::vector<uint32_t> idx;
        std::vector<double> d2;
        for (size_t i = b; i < e; ++i) {
          int n = tree.knn(pts[i], k, idx, d2);
          if (n < 3) {
            cov[i] = Eigen::Matrix3d::Identity();
            continue;
          }
          Eigen::Vector3d m = Eigen::Vector3d::Zero();
          Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
          for (int j = 0; j < n; ++j) {
            Eigen::Vector3d d = pts[idx[size_t(j)]] - pts[i];
            m += d;
            S += d * d.transpose();
          }
          m /= n;
          Eigen::Matrix3d C = S / n - m * m.transpose();
          Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
          Eigen::Matrix3d V = es.eigenvectors();
          cov[i] = V * Eigen::Vector3d(eps, 1, 1).asDiagonal() * V.transpose();
        }
      },
      256);
  return cov;
}

RegistrationResult gicp(const io::PointCloud& src, const io::PointCloud& tgt, const Eigen::Matrix4d& init,
                        const IcpOptions& o) {
  o.check();
  need_points(src, tgt);
  KdTree ttree(tgt.positions);
  // As Open3D: a cloud with normals gets plane covariances
  // I - (1 - eps) n n^T (eigenvalues eps along n, 1 across it).
  auto covs = [&](const io::PointCloud& pc, const KdTree* tree) {
    if (!pc.has_normals()) {
      if (tree) return estimate_covariances(pc.positions, *tree, o.cov_neighbours, o.cov_epsilon);
      KdTree t(pc.positions);
      return estimate_covariances(pc.positions, t, o.cov_neighbours, o.cov_epsilon);
    }
    std::vector<Eigen::Matrix3d> c(pc.size());
    for (size_t i = 0; i < pc.size(); ++i) {
      Eigen::Vector3d n = pc.normals[i].cast<double>();
      double l = n.norm();
      c[i] = l > 0 ? Eigen::Matrix3d(Eigen::Matrix3d::Identity() -
                                     (1 - o.cov_epsilon) * (n / l) * (n / l).transpose())
                   : Eigen::Matrix3d::Identity();
    }
    return c;
  };
  std::vector<Eigen::Matrix3d> ct = covs(tgt, &ttree), cs = covs(src, nullptr);
  const auto& q = tgt.positions;
  const auto& p = src.positions;
  return iterate(p, init, o, [&](const Eigen::Matrix4d& T) {
    Eigen::Matrix3d R = T.block<3, 3>(0, 0);
    return run_pass(Solver::gauss_newton_right, Eigen::Vector3d::Zero(), p, ttree, T, o.max_dist,
                    [&](Acc& a, size_t i, const Eigen::Vector3d& x, uint32_t j, double) {
                      // e = q - T p; M = (C_q + R C_p R^T)^-1; right perturbation T <- T exp(d).
                      Eigen::Matrix3d M = (ct[j] + R * cs[i] * R.transpose()).inverse();
                      Eigen::Vector3d e = q[j] - x;
                      double w = o.kernel.weight(std::sqrt(std::max(0.0, e.dot(M * e))));
                      Eigen::Matrix<double, 3, 6> J;
                      J.block<3, 3>(0, 0) = R * skew(p[i]);
                      J.block<3, 3>(0, 3) = -R;
                      Eigen::Matrix<double, 6, 3> JtM = J.transpose() * M;
                      a.H.noalias() += w * JtM * J;
                      a.b.noalias() += w * JtM * e;
                    });
  });
}

std::pair<double, double> pose_error(const Eigen::Matrix4d& est, const Eigen::Matrix4d& truth) {
  Eigen::Matrix3d d = truth.block<3, 3>(0, 0).transpose() * est.block<3, 3>(0, 0);
  double c = std::clamp((d.trace() - 1) / 2, -1.0, 1.0);
  return {std::acos(c) * 180.0 / M_PI, (est.block<3, 1>(0, 3) - truth.block<3, 1>(0, 3)).norm()};
}

Eigen::Matrix4d read_matrix4(const std::string& path) {
  std::istringstream s(read_text(path));
  Eigen::Matrix4d T;
  for (int i = 0; i < 16; ++i)
    if (!(s >> T(i / 4, i % 4))) fail(path, strf("matrix: expected 16 numbers, read %d", i));
  if (!T.allFinite()) fail(path, "matrix: non-finite entry");
  return T;
}

void write_matrix4(const std::string& path, const Eigen::Matrix4d& T) {
  std::string s;
  for (int i = 0; i < 4; ++i) s += strf("%.17g %.17g %.17g %.17g\n", T(i, 0), T(i, 1), T(i, 2), T(i, 3));
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp);
    f << s;
    close_checked(f, path);
  });
}

}  // namespace px::points
