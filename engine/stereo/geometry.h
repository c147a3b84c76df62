#pragma once
// Stereo geometry: calibration of a rectified pair, disparity -> depth,
// reprojection through a 4x4 Q (cv::reprojectImageTo3D semantics), coloured
// binary PLY, and evaluation against ground truth.
#include <array>
#include <functional>
#include <string>

#include "core/image.h"

namespace px::stereo {

// A rectified pair (Middlebury calib.txt fields). doffs = cx1 - cx0.
struct Calib {
  std::array<double, 9> cam0{}, cam1{};  // row-major 3x3 intrinsics
  // baseline in the file's units (mm for Middlebury), signed: -Tx of the
  // rectified right camera, negative for a rig whose right camera sits left
  // of the left one (its disparities d + doffs are negative, and so is B).
  double doffs = 0, baseline = 0;
  int width = 0, height = 0, ndisp = 0;
  double f() const { return cam0[0]; }
  double cx() const { return cam0[2]; }
  double cy() const { return cam0[5]; }
  // Q with [X Y Z W]^T = Q [x y d 1]^T, Z/W = f B / (d + doffs).
  std::array<double, 16> Q() const;
};

// Middlebury calib.txt: lines "key=value", cam0/cam1 as "[f 0 cx; 0 f cy; 0 0 1]".
Calib read_middlebury_calib(const std::string& path);
// Dispatches on the file: *.json goes to the hook below (set by the
// calibration module once it exists), anything else is read as calib.txt.
using JsonCalibReader = std::function<Calib(const std::string& path)>;
void set_json_calib_reader(JsonCalibReader reader);
Calib read_calibration(const std::string& path);

// Z = f B / (d + doffs) with B signed (see Calib); NaN where the disparity is
// NaN or Z is not positive (at infinity or behind the camera).
ImageF disparity_to_depth(const ImageF& disp, double f, double baseline, double doffs);
// XYZ per pixel (3 channels), NaN where invalid or W <= 0 (for a Q of
// stereoRectify's form, W > 0 exactly when Z > 0: in front of the camera).
ImageF reproject(const ImageF& disp, const std::array<double, 16>& Q);
// Binary little-endian PLY: float x y z, uchar red green blue; points with a
// NaN coordinate are dropped. `colour` (1 or 3 channels, 8-bit) may be empty.
// Returns the number of points written. Kept beside io::write_ply because it
// streams straight from the XYZ image as float (io writes double positions
// from a PointCloud, twice the size for a dense depth map).
size_t write_ply_points(const std::string& path, const ImageF& xyz, const ImageU8& colour);

// Evaluation over ground-truth-valid pixels (GT NaN or <= 0 = unknown; mask
// pixel 0 = skip). "all": invalid estimates count as bad (errors are over
// valid estimates); "valid": only pixels with an estimate.
struct EvalStats {
  size_t n = 0;                        // pixels evaluated
  double bad[4] = {};                  // bad-0.5, 1, 2, 4 (fractions)
  double invalid = 0;                  // fraction of n without an estimate
  double avgerr = 0, rms = 0, d1 = 0;  // d1: KITTI (> 3 px and > 5 %)
};
struct Eval {
  EvalStats all, valid;
};
Eval evaluate(const ImageF& disp, const ImageF& gt, const ImageU8* mask = nullptr);

}  // namespace px::stereo
