#include "opencv_stereo.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <vector>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/core/utility.hpp>

#include "core/error.h"

namespace px::bench {

std::string opencv_version() { return CV_VERSION; }

double opencv_stereo(const ImageU8& l, const ImageU8& r, int ndisp, const std::string& mode, int threads,
                     int reps, ImageF* disp) {
  cv::setNumThreads(threads);
  cv::Mat L(l.height(), l.width(), CV_8UC1, const_cast<uint8_t*>(l.data()), l.stride());
  cv::Mat R(r.height(), r.width(), CV_8UC1, const_cast<uint8_t*>(r.data()), r.stride());
  int nd = (ndisp + 15) / 16 * 16;
  cv::Ptr<cv::StereoMatcher> m;
  if (mode == "BM") {
    auto bm = cv::StereoBM::create(nd, 9);
    bm->setPreFilterCap(31);
    bm->setUniquenessRatio(10);
    bm->setSpeckleWindowSize(100);
    bm->setSpeckleRange(32);
    bm->setDisp12MaxDiff(1);
    m = bm;
  } else {
    int bs = 5;
    int cvmode = mode == "HH"     ? cv::StereoSGBM::MODE_HH
                 : mode == "3WAY" ? cv::StereoSGBM::MODE_SGBM_3WAY
                                  : cv::StereoSGBM::MODE_SGBM;
    if (mode != "HH" && mode != "3WAY" && mode != "SGBM") throw Error("opencv_stereo: unknown mode " + mode);
    m = cv::StereoSGBM::create(0, nd, bs, 8 * bs * bs, 32 * bs * bs, 1, 63, 10, 100, 2, cvmode);
  }
  cv::Mat out;
  std::vector<double> t;
  for (int i = 0; i < std::max(1, reps); ++i) {
    auto t0 = std::chrono::steady_clock::now();
    m->compute(L, R, out);
    t.push_back(std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  }
  std::sort(t.begin(), t.end());
  if (disp) {
    *disp = ImageF(l.width(), l.height(), 1);
    for (int y = 0; y < out.rows; ++y)
      for (int x = 0; x < out.cols; ++x) {
        int16_t v = out.at<int16_t>(y, x);
        disp->at(x, y) = v < 0 ? std::numeric_limits<float>::quiet_NaN() : v / 16.0f;
      }
  }
  return t[t.size() / 2];
}

}  // namespace px::bench
