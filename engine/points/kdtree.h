#pragma once
// CPU kd-tree over double positions (nanoflann). Queries are thread-safe.
// Distances are squared; results are sorted nearest first.
#include <Eigen/Core>
#include <cstdint>
#include <memory>
#include <vector>

namespace px::points {

class KdTree {
 public:
  // `pts` must outlive the tree and stay unchanged.
  explicit KdTree(const std::vector<Eigen::Vector3d>& pts, int leaf_size = 10);
  ~KdTree();
  KdTree(const KdTree&) = delete;
  KdTree& operator=(const KdTree&) = delete;

  size_t size() const { return pts_->size(); }
  const std::vector<Eigen::Vector3d>& points() const { return *pts_; }

  // The k nearest points.
  int knn(const Eigen::Vector3d& q, int k, std::vector<uint32_t>& idx, std::vector<double>& d2) const;
  // All points with distance < r.
  int radius(const Eigen::Vector3d& q, double r, std::vector<uint32_t>& idx, std::vector<double>& d2) const;
  // Open3D's hybrid search: at most k nearest, all within distance < r.
  int hybrid(const Eigen::Vector3d& q, double r, int k, std::vector<uint32_t>& idx,
             std::vector<double>& d2) const;
  // Nearest point within max_d (infinite by default); false when none.
  bool nearest(const Eigen::Vector3d& q, uint32_t& idx, double& d2, double max_d = -1) const;

 private:
  struct Impl;
  const std::vector<Eigen::Vector3d>* pts_;
  std::unique_ptr<Impl> impl_;
};

// Neighbourhood choice shared by normals, features and filters.
struct Neighbourhood {
  enum Kind { knn, radius, hybrid } kind = hybrid;
  int k = 30;
  double r = 1.0;
  static Neighbourhood Knn(int k) { return {knn, k, 0}; }
  static Neighbourhood Radius(double r) { return {radius, 0, r}; }
  static Neighbourhood Hybrid(double r, int k) { return {hybrid, k, r}; }
  int search(const KdTree& t, const Eigen::Vector3d& q, std::vector<uint32_t>& idx,
             std::vector<double>& d2) const;
  void check() const;
};

}  // namespace px::points
