#pragma once
// Two-view geometry of an image pair, classified as COLMAP does
// (EstimateTwoViewGeometry): E (five-point, on Camera::unproject'ed points), F
// (seven-point, eight-point LO) and H (DLT) by LO-RANSAC on the matches; the
// inlier ratios E/F and H/E (or H/F) pick the configuration, and the relative
// pose comes from E (or F with the cameras' intrinsics, or H) by cheirality.
// Both cameras with prior_focal take the calibrated path (E, F and H), any other
// pair the uncalibrated one (F and H). Pixel thresholds; E's threshold is
// max_error over the mean focal length of the two cameras.
#include <vector>

#include "sfm/ransac.h"
#include "sfm/types.h"

namespace px::sfm {

// COLMAP's TwoViewGeometry::ConfigurationType, with its numbers (database.db stores them).
enum class TwoViewConfig : int {
  undefined = 0,            // not estimated
  degenerate = 1,           // too few inliers for any model
  calibrated = 2,           // E explains the matches (E inliers > min_E_F_inlier_ratio F inliers)
  uncalibrated = 3,         // F does and E does not (or no prior focal lengths)
  planar = 4,               // H explains most matches and decomposes with translation
  panoramic = 5,            // H explains most matches and is a rotation (no translation)
  planar_or_panoramic = 6,  // H explains most matches, no pose could be chosen
  watermark = 7,            // the inliers are a pure image translation along the border
  multiple = 8,             // several models (COLMAP's multi-model estimation; read only)
};
const char* config_name(TwoViewConfig c);

struct TwoViewOptions {
  RansacOptions ransac{.max_error = 4, .min_inlier_ratio = 0.25};  // pixels
  int min_num_inliers = 15;
  double min_E_F_inlier_ratio = 0.95;
  double max_H_inlier_ratio = 0.8;
  // H with translation is still panoramic when one rotation explains this fraction of
  // H's inliers: COLMAP's test alone (H^T H ~ I within 1e-3) misses noisy pure rotations.
  double min_R_H_inlier_ratio = 0.95;
  bool detect_watermark = true;
  double watermark_min_inlier_ratio = 0.7;
  double watermark_border_size = 0.1;  // of the image diagonal
  double watermark_max_error = 4;      // pixels, of the translation model
  void check() const;
};

struct TwoViewGeometry {
  TwoViewConfig config = TwoViewConfig::degenerate;
  Mat3 E = Mat3::Zero(), F = Mat3::Zero(), H = Mat3::Zero();  // E normalised, F and H in pixels
  size_t num_E_inliers = 0, num_F_inliers = 0, num_H_inliers = 0;
  std::vector<Match> inlier_matches;  // of the model that decided the configuration
  bool has_pose = false;
  Pose cam2_from_cam1;   // |t| = 1; t = 0 when panoramic
  double tri_angle = 0;  // median triangulation angle of the inliers, radians
  // The same geometry seen from the second image (COLMAP's TwoViewGeometry::Invert).
  TwoViewGeometry inverted() const;
};

// `matches` index px1 (i1) and px2 (i2); throws px::Error for bad options or
// out-of-range match indices, never for degenerate geometry.
TwoViewGeometry estimate_two_view(const Camera& c1, const std::vector<Vec2>& px1, const Camera& c2,
                                  const std::vector<Vec2>& px2, const std::vector<Match>& matches,
                                  const TwoViewOptions& o = {});

}  // namespace px::sfm
