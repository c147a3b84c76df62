#include "points/features.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <nanoflann.hpp>

#include <cmath>
#include <random>

#include "core/error.h"
#include "core/parallel.h"

namespace px::points {
namespace {

// Open3D's ComputePairFeatures: (theta, alpha, phi, distance).
Eigen::Vector4d pair_features(const Eigen::Vector3d& p1, const Eigen::Vector3d& n1, const Eigen::Vector3d& p2,
                              const Eigen::Vector3d& n2) {
  Eigen::Vector4d r = Eigen::Vector4d::Zero();
  Eigen::Vector3d dp = p2 - p1;
  r(3) = dp.norm();
  if (r(3) == 0) return Eigen::Vector4d::Zero();
  Eigen::Vector3d a = n1, b = n2;
  double a1 = a.dot(dp) / r(3), a2 = b.dot(dp) / r(3);
  if (std::acos(std::abs(a1)) > std::acos(std::abs(a2))) {
    std::swap(a, b);
    dp = -dp;
    r(2) = -a2;
  } else {
    r(2) = a1;
  }
  Eigen::Vector3d v = dp.cross(a);
  double vn = v.norm();
  if (vn == 0) return Eigen::Vector4d::Zero();
  v /= vn;
  Eigen::Vector3d w = a.cross(v);
  r(1) = v.dot(b);
  r(0) = std::atan2(w.dot(b), a.dot(b));
  return r;
}

int bin(double v) { return std::clamp(int(std::floor(v)), 0, 10); }

struct FeatAdaptor {
  const std::vector<Fpfh>* f;
  size_t kdtree_get_point_count() const { return f->size(); }
  float kdtree_get_pt(size_t i, size_t d) const { return (*f)[i][d]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
using FeatTree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, FeatAdaptor>,
                                                     FeatAdaptor, 33, uint32_t>;

// Nearest feature in `in` for every feature of `q`.
std::vector<uint32_t> nearest_features(const std::vector<Fpfh>& q, const std::vector<Fpfh>& in) {
  FeatAdaptor a{&in};
  FeatTree tree(33, a, nanoflann::KDTreeSingleIndexAdaptorParams(15));
  tree.buildIndex();
  std::vector<uint32_t> out(q.size());
  parallel_for(
      q.size(),
      [&](size_t i) {
        uint32_t j = 0;
        float d;
        nanoflann::KNNResultSet<float, uint32_t> rs(1);
        rs.init(&j, &d);
        tree.findNeighbors(rs, q[i].data(), nanoflann::SearchParams(32, 0, false));
        out[i] = j;
      },
      64);
  return out;
}

Eigen::Matrix4d kabsch(const std::vector<Eigen::Vector3d>& p, const std::vector<Eigen::Vector3d>& q) {
  Eigen::Vector3d mp = Eigen::Vector3d::Zero(), mq = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < p.size(); ++i) mp += p[i], mq += q[i];
  mp /= double(p.size()), mq /= double(q.size());
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  for (size_t i = 0; i < p.size(); ++i) S += (p[i] - mp) * (q[i] - mq).transpose();
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(S, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  T.block<3, 3>(0, 0) = svd.matrixV() * D * svd.matrixU().transpose();
  T.block<3, 1>(0, 3) = mq - T.block<3, 3>(0, 0) * mp;
  return T;
}

}  // namespace

std::vector<Fpfh> compute_fpfh(const io::PointCloud& pc, const Neighbourhood& nb) {
  nb.check();
  if (!pc.has_normals()) throw Error("fpfh: the cloud has no normals (estimate them first)");
  size_t n = pc.size();
  KdTree tree(pc.positions);
  // One search per point serves both passes.
  std::vector<std::vector<uint32_t>> nbr(n);
  std::vector<std::vector<float>> dist(n);
  std::vector<Fpfh> spfh(n);
  parallel_chunks(
      n,
      [&](size_t b, size_t e, int) {
        std::vector<double> d2;
        for (size_t i = b; i < e; ++i) {
          int m = nb.search(tree, pc.positions[i], nbr[i], d2);
          dist[i].assign(d2.begin(), d2.end());
          Fpfh& h = spfh[i];
          h.fill(0.f);
          if (m <= 1) continue;
          double inc = 100.0 / (m - 1);
          Eigen::Vector3d p = pc.positions[i], np = pc.normals[i].cast<double>();
          // The first result is the point itself (distance 0).
          for (int k = 1; k < m; ++k) {
            uint32_t j = nbr[i][size_t(k)];
            Eigen::Vector4d f = pair_features(p, np, pc.positions[j], pc.normals[j].cast<double>());
            h[size_t(bin(11 * (f(0) + M_PI) / (2 * M_PI)))] += float(inc);
            h[size_t(11 + bin(11 * (f(1) + 1) * 0.5))] += float(inc);
            h[size_t(22 + bin(11 * (f(2) + 1) * 0.5))] += float(inc);
          }
        }
      },
      64);
  std::vector<Fpfh> out(n);
  parallel_chunks(
      n,
      [&](size_t b, size_t e, int) {
        for (size_t i = b; i < e; ++i) {
          double acc[33] = {}, sum[3] = {};
          for (size_t k = 1; k < nbr[i].size(); ++k) {
            double d = dist[i][k];
            if (d == 0) continue;
            const Fpfh& s = spfh[nbr[i][k]];
            for (int j = 0; j < 33; ++j) {
              double v = s[size_t(j)] / d;
              sum[j / 11] += v;
              acc[j] += v;
            }
          }
          for (double& s : sum)
            if (s != 0) s = 100.0 / s;
          for (int j = 0; j < 33; ++j) out[i][size_t(j)] = float(acc[j] * sum[j / 11] + spfh[i][size_t(j)]);
        }
      },
      64);
  return out;
}

void RansacOptions::check() const {
  check_option(max_dist > 0, "max_dist", "must be positive");
  check_option(ransac_n >= 3, "ransac_n", "must be at least 3");
  check_option(edge_length >= 0 && edge_length < 1, "edge_length", "must be in [0, 1)");
  check_option(distance_check >= 0, "distance_check", "must be non-negative");
  check_option(max_iterations > 0, "max_iterations", "must be positive");
  check_option(confidence > 0 && confidence < 1, "confidence", "must be in (0, 1)");
}

RegistrationResult ransac_registration(const io::PointCloud& src, const io::PointCloud& tgt,
                                       const std::vector<Fpfh>& fs, const std::vector<Fpfh>& ft,
                                       const RansacOptions& o) {
  o.check();
  if (fs.size() != src.size() || ft.size() != tgt.size())
    throw Error("ransac: one feature per point is required");
  if (src.size() < size_t(o.ransac_n) || tgt.size() < size_t(o.ransac_n))
    throw Error("ransac: too few points");
  std::vector<uint32_t> ij = nearest_features(fs, ft);
  std::vector<std::pair<uint32_t, uint32_t>> corr;
  if (o.mutual_filter) {
    std::vector<uint32_t> ji = nearest_features(ft, fs);
    for (uint32_t i = 0; i < ij.size(); ++i)
      if (ji[ij[i]] == i) corr.push_back({i, ij[i]});
  }
  // Open3D falls back to all matches when too few are mutual.
  if (corr.size() < size_t(3 * o.ransac_n)) {
    corr.clear();
    for (uint32_t i = 0; i < ij.size(); ++i) corr.push_back({i, ij[i]});
  }
  KdTree tree(tgt.positions);
  const auto& P = src.positions;
  const auto& Q = tgt.positions;
  double md2 = o.max_dist * o.max_dist;

  struct Hyp {
    bool valid = false;
    size_t inliers = 0;
    double err2 = 0;
    Eigen::Matrix4d T;
  };
  auto better = [](const Hyp& a, const Hyp& b) {  // Open3D's IsBetterRANSACThan, on counts
    if (!b.valid) return a.valid;
    if (!a.valid) return false;
    return a.inliers > b.inliers ||
           (a.inliers == b.inliers && a.err2 * double(b.inliers) < b.err2 * double(a.inliers));
  };
  Hyp best;
  std::atomic<size_t> best_inliers{0};
  // One hypothesis: sample, check, fit, check, score. Scoring stops early
  // once it can no longer beat the best inlier count (exact: same result).
  auto run = [&](int itr) {
    Hyp h;
    std::mt19937_64 rng(o.seed * 0x9E3779B97F4A7C15ull + uint64_t(itr));
    std::vector<Eigen::Vector3d> a(size_t(o.ransac_n)), b(size_t(o.ransac_n));
    for (int k = 0; k < o.ransac_n; ++k) {
      auto& c = corr[rng() % corr.size()];
      a[size_t(k)] = P[c.first];
      b[size_t(k)] = Q[c.second];
    }
    if (o.edge_length > 0)
      for (int u = 0; u < o.ransac_n; ++u)
        for (int v = u + 1; v < o.ransac_n; ++v) {
          double ls = (a[size_t(u)] - a[size_t(v)]).norm(), lt = (b[size_t(u)] - b[size_t(v)]).norm();
          if (ls < lt * o.edge_length || lt < ls * o.edge_length) return h;
        }
    h.T = kabsch(a, b);
    Eigen::Matrix3d R = h.T.block<3, 3>(0, 0);
    Eigen::Vector3d t = h.T.block<3, 1>(0, 3);
    if (o.distance_check > 0)
      for (int k = 0; k < o.ransac_n; ++k)
        if ((R * a[size_t(k)] + t - b[size_t(k)]).norm() > o.distance_check) return h;
    size_t n = P.size(), in = 0;
    for (size_t i = 0; i < n; ++i) {
      if ((i & 255) == 0 && in + (n - i) < best_inliers.load(std::memory_order_relaxed)) return h;
      uint32_t j;
      double d2;
      if (tree.nearest(R * P[i] + t, j, d2, o.max_dist) && d2 < md2) ++in, h.err2 += d2;
    }
    h.inliers = in;
    h.valid = in > 0;
    return h;
  };
  int est_k = o.max_iterations;
  const int batch = 64;
  std::vector<Hyp> hs(static_cast<size_t>(batch));
  for (int start = 0; start < est_k; start += batch) {
    int m = std::min(batch, est_k - start);
    parallel_for(
        size_t(m), [&](size_t k) { hs[k] = run(start + int(k)); }, 1);
    // Reduce in iteration order; the early-stop bound follows Open3D.
    for (int k = 0; k < m && start + k < est_k; ++k) {
      if (!better(hs[size_t(k)], best)) continue;
      best = hs[size_t(k)];
      best_inliers = best.inliers;
      double fit = double(best.inliers) / double(P.size());
      double ek = std::log(1 - o.confidence) / std::log(1 - std::pow(fit, o.ransac_n));
      if (ek < est_k) est_k = int(std::ceil(ek));
    }
  }
  RegistrationResult r;
  if (!best.valid) return r;
  r.T = best.T;
  // Classic RANSAC's last step (Fischler & Bolles; PCL's prerejective
  // alignment does the same): re-fit on the consensus set of feature
  // matches, kept only when it scores at least as well.
  if (o.refit) {
    Eigen::Matrix4d T = best.T;
    for (int pass = 0; pass < 2; ++pass) {
      std::vector<Eigen::Vector3d> a, b;
      Eigen::Matrix3d R = T.block<3, 3>(0, 0);
      Eigen::Vector3d t = T.block<3, 1>(0, 3);
      for (auto& c : corr)
        if ((R * P[c.first] + t - Q[c.second]).squaredNorm() < md2)
          a.push_back(P[c.first]), b.push_back(Q[c.second]);
      if (a.size() < size_t(o.ransac_n)) break;
      T = kabsch(a, b);
    }
    RegistrationResult e = evaluate_registration(P, tree, T, o.max_dist);
    if (e.correspondences >= best.inliers) r.T = T;
  }
  RegistrationResult e = evaluate_registration(P, tree, r.T, o.max_dist);
  r.correspondences = e.correspondences;
  r.fitness = e.fitness;
  r.inlier_rmse = e.inlier_rmse;
  r.iterations = est_k;
  r.converged = true;
  return r;
}

std::vector<size_t> iss_keypoints(const io::PointCloud& pc, double r, double nms_r, double g21, double g32,
                                  int min_nb) {
  check_option(r > 0, "iss radius", "must be positive");
  check_option(nms_r > 0, "iss non-max radius", "must be positive");
  size_t n = pc.size();
  KdTree tree(pc.positions);
  std::vector<double> l3(n, -1);
  parallel_chunks(
      n,
      [&](size_t b, size_t e, int) {
        std::vector<uint32_t> idx;
        std::vector<double> d2;
        for (size_t i = b; i < e; ++i) {
          int m = tree.radius(pc.positions[i], r, idx, d2);
          if (m < min_nb) continue;
          Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
          Eigen::Vector3d mu = Eigen::Vector3d::Zero();
          for (uint32_t j : idx) mu += pc.positions[j] - pc.positions[i];
          mu /= m;
          for (uint32_t j : idx) {
            Eigen::Vector3d d = pc.positions[j] - pc.positions[i] - mu;
            C += d * d.transpose();
          }
          C /= m;
          Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es;
          es.computeDirect(C);
          double e1 = es.eigenvalues()[2], e2 = es.eigenvalues()[1], e3 = es.eigenvalues()[0];
          if (e1 > 0 && e2 > 0 && e2 / e1 < g21 && e3 / e2 < g32) l3[i] = e3;
        }
      },
      256);
  std::vector<char> keep(n, 0);
  parallel_chunks(
      n,
      [&](size_t b, size_t e, int) {
        std::vector<uint32_t> idx;
        std::vector<double> d2;
        for (size_t i = b; i < e; ++i) {
          if (l3[i] <= 0) continue;
          tree.radius(pc.positions[i], nms_r, idx, d2);
          bool mx = true;
          for (uint32_t j : idx)
            if (l3[j] > l3[i] || (l3[j] == l3[i] && j < i)) {
              mx = false;
              break;
            }
          keep[i] = mx;
        }
      },
      256);
  std::vector<size_t> out;
  for (size_t i = 0; i < n; ++i)
    if (keep[i]) out.push_back(i);
  return out;
}

double model_resolution(const io::PointCloud& pc) {
  size_t n = pc.size();
  if (n < 2) return 0;
  KdTree tree(pc.positions);
  int nc = chunk_count(n, 1024);
  std::vector<double> sums(size_t(nc), 0.0);
  parallel_chunks(
      n,
      [&](size_t b, size_t e, int c) {
        std::vector<uint32_t> idx;
        std::vector<double> d2;
        for (size_t i = b; i < e; ++i) {
          int m = tree.knn(pc.positions[i], 2, idx, d2);
          sums[size_t(c)] += std::sqrt(d2[size_t(m - 1)]);  // [0] is the point itself
        }
      },
      1024);
  double s = 0;
  for (double v : sums) s += v;
  return s / double(n);
}

}  // namespace px::points
