#pragma once
// Absolute pose of a calibrated camera from 2D-3D correspondences: Lambda Twist
// P3P in LO-RANSAC (LO: EPnP and Levenberg-Marquardt on the inliers), then a final
// refinement on the inliers, as COLMAP's EstimateAbsolutePose + RefineAbsolutePose.
// The threshold is in pixels, applied in normalised coordinates as
// max_error / mean focal length; points behind the camera are outliers.
#include <vector>

#include "sfm/ransac.h"
#include "sfm/types.h"

namespace px::sfm {

struct AbsolutePoseOptions {
  RansacOptions ransac{.max_error = 12, .min_inlier_ratio = 0.25};  // pixels (COLMAP's abs_pose_max_error)
  int min_num_inliers = 30;                                         // COLMAP's abs_pose_min_num_inliers
  bool refine = true;                                               // final LM on the inliers
  void check() const;
};

struct AbsolutePose {
  bool success = false;           // at least min_num_inliers inliers
  Pose pose;                      // world-to-camera
  std::vector<char> inlier_mask;  // per correspondence, of the returned pose
  size_t num_inliers = 0;
};

// Throws px::Error for bad options or pixels/world of different sizes.
AbsolutePose estimate_absolute_pose(const Camera& camera, const std::vector<Vec2>& pixels,
                                    const std::vector<Vec3>& world, const AbsolutePoseOptions& o = {});

}  // namespace px::sfm
