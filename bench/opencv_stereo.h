#pragma once
// OpenCV stereo peers for `parallax bench stereo` (built only when OpenCV is
// found; the engine never depends on it). PX_HAVE_OPENCV is defined for the
// parallax target when this library is linked.
#include <string>

#include "core/image.h"

namespace px::bench {

// mode: "SGBM" (5 paths), "HH" (8 paths), "3WAY", "BM". Runs with `threads`
// OpenCV threads. Returns the median wall time in ms of `reps` runs; the last
// disparity goes to `disp` (float pixels, NaN invalid) when non-null.
// Settings: numDisparities = ndisp, blockSize 5 (BM 9, after XSOBEL
// prefilter cap 31), P1 = 8*bs^2, P2 = 32*bs^2, uniqueness 10, speckle window 100 /
// range 2 px, disp12MaxDiff 1, preFilterCap 63.
double opencv_stereo(const ImageU8& left_gray, const ImageU8& right_gray, int ndisp, const std::string& mode,
                     int threads, int reps, ImageF* disp);
std::string opencv_version();

}  // namespace px::bench
