#pragma once
// Bouguet stereo rectification (as cv::stereoRectify) and the undistort /
// rectify maps with a CPU bilinear remap (the reference for the GPU kernel).
#include <Eigen/Core>

#include "core/image.h"
#include "geometry/camera.h"

namespace px::calib {

using geometry::Camera;
using geometry::Mat3;
using geometry::Vec2;
using geometry::Vec3;
using Mat34 = Eigen::Matrix<double, 3, 4>;

struct Roi {
  int x = 0, y = 0, width = 0, height = 0;
};

struct Rectification {
  int width = 0, height = 0;                          // rectified image size
  Mat3 R1 = Mat3::Identity(), R2 = Mat3::Identity();  // camera -> rectified camera rotations
  Mat34 P1 = Mat34::Zero(), P2 = Mat34::Zero();       // rectified projections; P2(0,3) = f * Tx
  Eigen::Matrix4d Q =
      Eigen::Matrix4d::Zero();  // (u, v, disparity, 1) -> homogeneous 3D, left rectified frame
  Roi roi1, roi2;               // rectangles holding only valid pixels
  bool vertical = false;        // cameras stacked vertically: epipolar lines are columns
};

struct RectifyOptions {
  // -1: keep the focal length (OpenCV's default); 0: zoom so every pixel is
  // valid; 1: shrink so every source pixel stays visible; between: blend.
  double alpha = -1;
  bool zero_disparity = true;  // same principal point in both (CALIB_ZERO_DISPARITY)
  int width = 0, height = 0;   // output size, 0 = input size
  void check() const;
};

// x_right = R x_left + T.
Rectification stereo_rectify(const Camera& left, const Camera& right, const Mat3& R, const Vec3& T,
                             const RectifyOptions& opt = {});

// A distorted pixel of `cam` -> its position in the image rectified by (Rr, P).
Vec2 rectify_point(const Camera& cam, const Mat3& Rr, const Mat34& P, const Vec2& px);

// Map of source pixel positions (2 channels: x, y) for each output pixel,
// like cv::initUndistortRectifyMap. For plain undistortion pass Rr = I and
// P = [K_new | 0].
ImageF rectify_map(const Camera& cam, const Mat3& Rr, const Mat34& P, int width, int height);

// Bilinear remap; pixels whose source falls outside the image get `border`.
ImageF remap_bilinear(const ImageF& src, const ImageF& map, float border = 0.f);

}  // namespace px::calib
