#include "points/kdtree.h"

#include <nanoflann.hpp>

#include <algorithm>
#include <limits>

#include "core/error.h"

namespace px::points {
namespace {

struct Adaptor {
  const std::vector<Eigen::Vector3d>* p;
  size_t kdtree_get_point_count() const { return p->size(); }
  double kdtree_get_pt(size_t i, size_t d) const { return (*p)[i][int(d)]; }
  template <class B>
  bool kdtree_get_bbox(B&) const {
    return false;
  }
};
using Tree =
    nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor>, Adaptor, 3, uint32_t>;

// k nearest with a distance bound (hybrid search and bounded nearest).
struct BoundedKnn {
  int cap, count = 0;
  uint32_t* idx;
  double* d;
  double bound;
  BoundedKnn(int k, double b, uint32_t* i, double* dd) : cap(k), idx(i), d(dd), bound(b) {}
  size_t size() const { return size_t(count); }
  bool full() const { return count == cap; }
  double worstDist() const { return count == cap ? d[cap - 1] : bound; }
  bool addPoint(double dist, uint32_t index) {
    if (dist >= worstDist()) return true;
    int i = count < cap ? count++ : cap - 1;
    for (; i > 0 && d[i - 1] > dist; --i) {
      d[i] = d[i - 1];
      idx[i] = idx[i - 1];
    }
    d[i] = dist;
    idx[i] = index;
    return true;
  }
};

}  // namespace

struct KdTree::Impl {
  Adaptor a;
  Tree tree;
  Impl(const std::vector<Eigen::Vector3d>* p, int leaf)
      : a{p}, tree(3, a, nanoflann::KDTreeSingleIndexAdaptorParams(size_t(leaf))) {
    tree.buildIndex();
  }
};

KdTree::KdTree(const std::vector<Eigen::Vector3d>& pts, int leaf)
    : pts_(&pts), impl_(std::make_unique<Impl>(&pts, leaf)) {}
KdTree::~KdTree() = default;

int KdTree::knn(const Eigen::Vector3d& q, int k, std::vector<uint32_t>& idx, std::vector<double>& d2) const {
  return hybrid(q, std::numeric_limits<double>::infinity(), k, idx, d2);
}

int KdTree::hybrid(const Eigen::Vector3d& q, double r, int k, std::vector<uint32_t>& idx,
                   std::vector<double>& d2) const {
  k = int(std::min<size_t>(size_t(std::max(k, 0)), size()));
  idx.resize(size_t(k));
  d2.resize(size_t(k));
  if (k == 0) return 0;
  BoundedKnn rs(k, std::isinf(r) ? std::numeric_limits<double>::max() : r * r, idx.data(), d2.data());
  impl_->tree.findNeighbors(rs, q.data(), nanoflann::SearchParams(32, 0, true));
  idx.resize(size_t(rs.count));
  d2.resize(size_t(rs.count));
  return rs.count;
}

int KdTree::radius(const Eigen::Vector3d& q, double r, std::vector<uint32_t>& idx,
                   std::vector<double>& d2) const {
  std::vector<std::pair<uint32_t, double>> m;
  nanoflann::RadiusResultSet<double, uint32_t> rs(r * r, m);
  impl_->tree.findNeighbors(rs, q.data(), nanoflann::SearchParams(32, 0, true));
  std::sort(m.begin(), m.end(), [](auto& a, auto& b) {
    return a.second < b.second || (a.second == b.second && a.first < b.first);
  });
  idx.resize(m.size());
  d2.resize(m.size());
  for (size_t i = 0; i < m.size(); ++i) idx[i] = m[i].first, d2[i] = m[i].second;
  return int(m.size());
}

bool KdTree::nearest(const Eigen::Vector3d& q, uint32_t& idx, double& d2, double max_d) const {
  if (size() == 0) return false;
  BoundedKnn rs(1, max_d < 0 ? std::numeric_limits<double>::max() : max_d * max_d, &idx, &d2);
  impl_->tree.findNeighbors(rs, q.data(), nanoflann::SearchParams(32, 0, false));
  return rs.count == 1;
}

int Neighbourhood::search(const KdTree& t, const Eigen::Vector3d& q, std::vector<uint32_t>& idx,
                          std::vector<double>& d2) const {
  switch (kind) {
    case knn:
      return t.knn(q, k, idx, d2);
    case radius:
      return t.radius(q, r, idx, d2);
    default:
      return t.hybrid(q, r, k, idx, d2);
  }
}

void Neighbourhood::check() const {
  if (kind != radius) check_option(k > 0, "k", "must be positive");
  if (kind != knn) check_option(r > 0, "radius", "must be positive");
}

}  // namespace px::points
