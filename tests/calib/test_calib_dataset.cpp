// The real chessboard set (25 pairs, 640x512, 9x6): detection count and the
// RMS / rectification targets measured against OpenCV 4.6 on this data.
#include <catch2/catch.hpp>

#include "calib/pipeline.h"
#include "core/fs.h"
#include "test_util.h"

using namespace px;
using namespace px::calib;

namespace {
std::vector<std::string> files(const std::string& pattern) {
  std::vector<std::string> out;
  for (const auto& p : glob_paths(test::data("stereo/calib-chessboard/" + pattern)))
    out.push_back(p.string());
  return out;
}
}  // namespace

TEST_CASE("calib-chessboard: detection, mono and stereo RMS, rectification", "[dataset]") {
  const ChessboardOptions board;  // 9x6
  const DetectedViews d = detect_stereo_views(files("left*.jpg"), files("right*.jpg"), board, 1.0);
  INFO("pairs found " << d.used.size());
  REQUIRE(d.used.size() >= 24);  // OpenCV: 24 of 25
  const MonoCalibration ml = calibrate_mono(d.left, d.width, d.height);
  const MonoCalibration mr = calibrate_mono(d.right, d.width, d.height);
  // OpenCV: 0.150 (left), 0.162 (right); we must be within 5 %.
  CHECK(ml.rms <= 0.150 * 1.05);
  CHECK(mr.rms <= 0.162 * 1.05);
  for (bool fix : {true, false}) {
    const StereoCalibration s = calibrate_stereo(d.left, d.right, ml, mr, fix);
    INFO("fix_intrinsics " << fix);
    CHECK(s.rms <= 0.180 * 1.05);  // OpenCV: 0.180
    // Baseline about 3.8 squares. T.x > 0: this set's "right" camera sits left of the "left" one.
    CHECK(std::abs(s.T.x()) > 3.0);
    const Rectification r = stereo_rectify(s.left, s.right, s.R, s.T);
    CHECK(rectified_row_error(s.left, s.right, r, d.left, d.right) <= 0.134);  // OpenCV: 0.134
  }
}

TEST_CASE("calib-chessboard: asking for another board size finds nothing", "[dataset]") {
  // A 9x6 board contains 8x6 and 9x5 grids; a wrong board must never be reported.
  const auto paths = files("left1*.jpg");
  for (const auto& [cols, rows] : {std::pair{8, 6}, std::pair{9, 5}, std::pair{10, 6}, std::pair{7, 4}}) {
    ChessboardOptions b;
    b.cols = cols, b.rows = rows;
    const DetectedViews d = detect_views(paths, b, 1.0);
    INFO(cols << "x" << rows);
    CHECK(d.used.empty());
    CHECK(d.rejected.size() == paths.size());
  }
}
