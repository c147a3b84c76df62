#pragma once
// Local registration of a source cloud onto a target: T maps source
// coordinates to target coordinates. Results follow Open3D's definitions:
// fitness = (source points with a target neighbour within max_dist) /
// |source|, inlier_rmse = RMS distance over those pairs, both evaluated at
// the returned T. Each iteration makes one nearest-neighbour pass that both
// scores the current T and builds the next update; iteration stops when
// fitness and RMSE change by less than the relative thresholds (Open3D's
// ICPConvergenceCriteria) or after max_iterations.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "io/point_cloud.h"
#include "points/kdtree.h"

namespace px::points {

using Matrix6d = Eigen::Matrix<double, 6, 6>;
using Vector6d = Eigen::Matrix<double, 6, 1>;

// Weights w(r) for iteratively reweighted least squares (Open3D's kernels).
struct RobustKernel {
  enum Kind { none, huber, cauchy, tukey } kind = none;
  double k = 1.0;
  double weight(double r) const;
  static RobustKernel parse(const std::string& s);  // "none", "huber:0.5", "cauchy", "tukey:1"
};

struct IcpOptions {
  double max_dist = 1.0;  // correspondence distance
  int max_iterations = 30;
  double relative_fitness = 1e-6, relative_rmse = 1e-6;
  RobustKernel kernel;
  int cov_neighbours = 20;    // GICP covariance neighbourhood
  double cov_epsilon = 1e-3;  // GICP plane regularisation: eigenvalues (1, 1, eps)
  void check() const;
};

struct RegistrationResult {
  Eigen::Matrix4d T = Eigen::Matrix4d::Identity();
  double fitness = 0, inlier_rmse = 0;
  size_t correspondences = 0;
  int iterations = 0;
  bool converged = false;
};

// Fitness and inlier RMSE of T without changing it.
RegistrationResult evaluate_registration(const std::vector<Eigen::Vector3d>& src, const KdTree& tgt,
                                         const Eigen::Matrix4d& T, double max_dist);

RegistrationResult icp_point_to_point(const io::PointCloud& src, const io::PointCloud& tgt,
                                      const Eigen::Matrix4d& init, const IcpOptions& o);
// Needs target normals.
RegistrationResult icp_point_to_plane(const io::PointCloud& src, const io::PointCloud& tgt,
                                      const Eigen::Matrix4d& init, const IcpOptions& o);
// Generalized-ICP (Segal et al. 2009) in small_gicp's form: Gauss-Newton
// on the se(3) right perturbation, multi-threaded linearisation. Per-point
// covariances are plane-regularised (eigenvalues eps, 1, 1): from the
// normals when the cloud has them (as Open3D does), else from
// cov_neighbours nearest points.
RegistrationResult gicp(const io::PointCloud& src, const io::PointCloud& tgt, const Eigen::Matrix4d& init,
                        const IcpOptions& o);

// Plane-regularised covariances, one per point.
std::vector<Eigen::Matrix3d> estimate_covariances(const std::vector<Eigen::Vector3d>& pts, const KdTree& tree,
                                                  int k, double eps);

// NDT (Biber & Strasser; Magnusson's formulation as PCL implements it): the
// target is summarised by per-voxel Gaussians (>= 6 points, covariance
// eigenvalues clamped to 1% of the largest); the score mixes each Gaussian
// with a uniform outlier term (PCL's d1/d2 from outlier_ratio and
// resolution). Each iteration takes the Newton step of the full Hessian
// (with the second-order point term), normalised, and runs More-Thuente's
// line search from its length, capped at step_size, with minimum step
// transformation_epsilon / 2; iteration stops when a step is shorter than
// transformation_epsilon or after max_iterations. Departures from PCL: the
// pose is perturbed in se(3) (rotation vector about the world origin, plus
// translation) rather than Euler angles. Each transformed point scores
// against its voxel and the 6 face neighbours (PCL's DIRECT7).
// fitness/inlier_rmse are reported as for ICP with max_dist = resolution.
struct NdtOptions {
  double resolution = 1.0;
  int max_iterations = 35;
  double step_size = 0.1;                // longest line-search step (PCL setStepSize)
  double transformation_epsilon = 1e-4;  // PCL's tutorial uses 0.01
  double outlier_ratio = 0.55;
  void check() const;
};
RegistrationResult ndt(const io::PointCloud& src, const io::PointCloud& tgt, const Eigen::Matrix4d& init,
                       const NdtOptions& o);

// Rotation angle (degrees) and translation distance between two poses.
std::pair<double, double> pose_error(const Eigen::Matrix4d& est, const Eigen::Matrix4d& truth);
// 4x4 matrix from text (16 numbers, row-major); throws naming the file.
Eigen::Matrix4d read_matrix4(const std::string& path);
void write_matrix4(const std::string& path, const Eigen::Matrix4d& T);

}  // namespace px::points
