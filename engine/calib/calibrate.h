#pragma once
// Camera calibration from views of a planar target (Z = 0 in board
// coordinates): Zhang's closed-form initialisation, then Levenberg-Marquardt
// over intrinsics, distortion and per-view poses (mono), or over the
// left-right transform, the left poses and optionally both intrinsics (stereo).
#include <vector>

#include "geometry/camera.h"

namespace px::calib {

using geometry::Camera;
using geometry::Mat3;
using geometry::Vec2;
using geometry::Vec3;

struct CalibFlags {
  bool fix_aspect = false;           // keep fx/fy at its initial value (OpenCV CALIB_FIX_ASPECT_RATIO)
  bool fix_principal_point = false;  // cx, cy stay at the image centre ((w-1)/2, (h-1)/2)
  bool zero_tangent = false;         // p1 = p2 = 0
  bool fix_k3 = false;               // k3 = 0
  bool rational = false;             // also estimate k4, k5, k6
  int max_iterations = 100;
};

// One view: board points (Z = 0) and their detected pixels, same order.
struct View {
  std::vector<Vec3> object;
  std::vector<Vec2> image;
};

struct Pose {
  Vec3 r = Vec3::Zero();  // axis-angle, board -> camera
  Vec3 t = Vec3::Zero();
  Mat3 R() const { return geometry::rodrigues(r); }
};

struct MonoCalibration {
  Camera camera;
  std::vector<Pose> poses;       // per view
  std::vector<double> view_rms;  // per view, px
  double rms = 0;                // over all points: sqrt(sum |e|^2 / N)
  int iterations = 0;
};

struct StereoCalibration {
  Camera left, right;
  // x_right = R x_left + T (OpenCV's convention); T in board units.
  Mat3 R = Mat3::Identity();
  Vec3 T = Vec3::Zero();
  Mat3 E = Mat3::Zero(), F = Mat3::Zero();
  std::vector<Pose> poses;       // left camera, per view
  std::vector<double> view_rms;  // per view, both cameras together
  std::vector<double> view_rms_left, view_rms_right;
  double rms = 0;  // over all points of both cameras
  int iterations = 0;
};

// Board corners (i * square, j * square, 0), row-major like Chessboard::corners.
std::vector<Vec3> board_points(int cols, int rows, double square);

// Throws px::Error when there are too few views or points.
MonoCalibration calibrate_mono(const std::vector<View>& views, int width, int height,
                               const CalibFlags& flags = {});

// left[v] and right[v] see the same board points. The initial cameras come
// from mono calibrations; fix_intrinsics keeps them (OpenCV CALIB_FIX_INTRINSIC),
// otherwise they are refined jointly under `flags`.
StereoCalibration calibrate_stereo(const std::vector<View>& left, const std::vector<View>& right,
                                   const MonoCalibration& mono_left, const MonoCalibration& mono_right,
                                   bool fix_intrinsics, const CalibFlags& flags = {});

// Reprojection error of each point of a view (px).
std::vector<double> reprojection_errors(const Camera& cam, const Pose& pose, const View& view);

// Pose of a planar board from a homography (used for initialisation and by
// callers that need a pose for one view with a known camera).
Pose pose_from_homography(const Mat3& K, const Mat3& H);
Mat3 find_homography(const std::vector<Vec2>& src, const std::vector<Vec2>& dst);

}  // namespace px::calib
