#pragma once
// Calibration JSON files (documented in docs/formats.md, "Calibration").
// Readers throw px::Error naming the file and the field; writers are atomic.
#include <string>
#include <vector>

#include "calib/calibrate.h"
#include "calib/rectify.h"

namespace px::calib {

// What a calibration run saw, written alongside the result.
struct CalibRecord {
  int cols = 0, rows = 0;
  double square = 1;
  std::vector<std::string> views;     // image (or "left|right" pair) names used, in view order
  std::vector<std::string> rejected;  // names where no board was found
};

struct StereoCalib {
  Camera left, right;
  Mat3 R = Mat3::Identity();
  Vec3 T = Vec3::Zero();
  Mat3 E = Mat3::Zero(), F = Mat3::Zero();
  double rms = 0;
  Rectification rect;  // from the file, or computed with default options when absent
};

void write_mono_calib(const std::string& path, const MonoCalibration& c, const CalibRecord& rec);
void write_stereo_calib(const std::string& path, const StereoCalibration& c, const Rectification& rect,
                        const CalibRecord& rec);

// The camera of a mono file, or the left camera of a stereo file.
Camera load_camera(const std::string& path);
// A stereo file, as `stereo match --calib` and `stereo rectify` read it.
StereoCalib load_stereo_calib(const std::string& path);

// OpenCV FileStorage YAML ("%YAML:1.0", !!opencv-matrix): stereo files hold
// image_width, image_height, K1 D1 K2 D2 R T E F and, when rectified,
// R1 R2 P1 P2 Q; mono files hold image_width, image_height, K, D. The reader
// takes that subset of YAML (what cv::FileStorage writes). OpenCV's files
// carry no valid regions: the reader recomputes roi1/roi2 with the default
// rectification options.
void write_opencv_yaml(const std::string& path, const StereoCalib& c);
void write_opencv_yaml(const std::string& path, const Camera& c);
StereoCalib read_opencv_yaml_stereo(const std::string& path);
Camera read_opencv_yaml_camera(const std::string& path);

// Writes a loaded stereo calibration back as JSON (for conversions).
void write_stereo_calib(const std::string& path, const StereoCalib& c);

}  // namespace px::calib
