#pragma once
// From image files to calibration views: detection over a set of images,
// with rejected images recorded, and the rectification quality measure.
#include <string>
#include <vector>

#include "calib/calibrate.h"
#include "calib/chessboard.h"
#include "calib/rectify.h"

namespace px::calib {

struct DetectedViews {
  int width = 0, height = 0;
  std::vector<View> left, right;      // right stays empty for mono
  std::vector<std::string> used;      // file names (stereo: "left|right") per view
  std::vector<std::string> rejected;  // no board found (in either image, for stereo)
};

// Throws px::Error for unreadable files or images of differing sizes.
DetectedViews detect_views(const std::vector<std::string>& paths, const ChessboardOptions& board,
                           double square);
// Pairs by position in the two lists, which must have the same length.
DetectedViews detect_stereo_views(const std::vector<std::string>& left, const std::vector<std::string>& right,
                                  const ChessboardOptions& board, double square);

// Mean |y_left - y_right| (x for vertical rigs) of matching corners after
// undistortion and rectification: 0 for a perfect calibration.
double rectified_row_error(const Camera& left, const Camera& right, const Rectification& r,
                           const std::vector<View>& vl, const std::vector<View>& vr);

}  // namespace px::calib
