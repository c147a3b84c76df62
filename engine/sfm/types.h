#pragma once
// Structure from motion: the shared data model (COLMAP's, so models and
// databases round-trip). Pixel convention is COLMAP's: the centre of the
// top-left pixel is (0.5, 0.5). Poses are world-to-camera (R, t): x_cam =
// R x_world + t, OpenCV axes (camera looks down +z).
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace px::sfm {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// COLMAP model ids, in COLMAP's numbering.
enum class CameraModel : int { simple_pinhole = 0, pinhole = 1, simple_radial = 2, radial = 3, opencv = 4 };

// "SIMPLE_RADIAL" etc.; parse throws px::Error naming `where`.
const char* model_name(CameraModel m);
CameraModel parse_model(const std::string& name, const std::string& where);
// Parameter count in COLMAP's order:
//   SIMPLE_PINHOLE f cx cy | PINHOLE fx fy cx cy | SIMPLE_RADIAL f cx cy k |
//   RADIAL f cx cy k1 k2   | OPENCV fx fy cx cy k1 k2 p1 p2
int model_params(CameraModel m);

struct Camera {
  uint32_t id = 0;
  CameraModel model = CameraModel::simple_radial;
  int width = 0, height = 0;
  std::vector<double> params;
  bool prior_focal = false;  // focal from EXIF (trusted), else the default guess

  // A camera of `model` with focal `f`, principal point at the image centre, no distortion.
  static Camera make(CameraModel model, int width, int height, double f);
  double fx() const;
  double fy() const;
  double cx() const;
  double cy() const;
  // Normalised image coordinates (x/z, y/z) <-> pixels, with the model's distortion.
  Vec2 project(const Vec2& xn) const;
  Vec2 unproject(const Vec2& px) const;
};

// A SIFT keypoint (pixels, COLMAP convention), scale in pixels, orientation in radians.
struct Keypoint {
  float x = 0, y = 0, scale = 1, orientation = 0;
};

struct FeatureSet {
  std::vector<Keypoint> keypoints;
  std::vector<uint8_t> descriptors;  // [n][128], COLMAP's uint8 layout
  size_t size() const { return keypoints.size(); }
  const uint8_t* descriptor(size_t i) const { return descriptors.data() + i * 128; }
};

// One correspondence between keypoint i1 of the first image and i2 of the second.
struct Match {
  uint32_t i1 = 0, i2 = 0;
};

struct Pose {
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();  // world-to-camera rotation
  Vec3 t = Vec3::Zero();
  Mat3 R() const { return q.toRotationMatrix(); }
  Vec3 center() const { return -(q.conjugate() * t); }
  Vec3 apply(const Vec3& x) const { return q * x + t; }
};

constexpr int64_t kNoPoint = -1;

struct Image {
  uint32_t id = 0, camera_id = 0;
  std::string name;  // relative to the image folder
  bool registered = false;
  Pose pose;
  std::vector<Vec2> points2D;        // the keypoints' pixel positions
  std::vector<int64_t> point3D_ids;  // per point2D, kNoPoint when not triangulated
};

struct TrackElement {
  uint32_t image_id = 0, point2D_idx = 0;
};

struct Point3D {
  Vec3 xyz = Vec3::Zero();
  uint8_t rgb[3] = {0, 0, 0};
  double error = 0;  // mean reprojection error, pixels
  std::vector<TrackElement> track;
};

struct Reconstruction {
  std::map<uint32_t, Camera> cameras;
  std::map<uint32_t, Image> images;
  std::map<int64_t, Point3D> points;
  int64_t next_point_id = 1;
};

}  // namespace px::sfm
