#include "sfm/types.h"

#include "core/error.h"
#include "geometry/camera.h"

namespace px::sfm {

namespace {
struct ModelInfo {
  CameraModel model;
  const char* name;
  int params;
};
constexpr ModelInfo kModels[] = {{CameraModel::simple_pinhole, "SIMPLE_PINHOLE", 3},
                                 {CameraModel::pinhole, "PINHOLE", 4},
                                 {CameraModel::simple_radial, "SIMPLE_RADIAL", 4},
                                 {CameraModel::radial, "RADIAL", 5},
                                 {CameraModel::opencv, "OPENCV", 8}};

const ModelInfo& info(CameraModel m) {
  for (auto& i : kModels)
    if (i.model == m) return i;
  throw Error("camera model id " + std::to_string(int(m)) + " is not supported");
}

geometry::Distortion distortion(const Camera& c) {
  const auto& p = c.params;
  switch (c.model) {
    case CameraModel::simple_radial:
      return geometry::Distortion::opencv(p[3], 0, 0, 0);
    case CameraModel::radial:
      return geometry::Distortion::opencv(p[3], p[4], 0, 0);
    case CameraModel::opencv:
      return geometry::Distortion::opencv(p[4], p[5], p[6], p[7]);
    default:
      return {};
  }
}
}  // namespace

const char* model_name(CameraModel m) { return info(m).name; }
int model_params(CameraModel m) { return info(m).params; }

CameraModel parse_model(const std::string& name, const std::string& where) {
  for (auto& i : kModels)
    if (name == i.name) return i.model;
  fail(where,
       "camera model '" + name + "': expected SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL or OPENCV");
}

Camera Camera::make(CameraModel model, int width, int height, double f) {
  Camera c;
  c.model = model;
  c.width = width;
  c.height = height;
  double cx = width / 2.0, cy = height / 2.0;
  switch (model) {
    case CameraModel::simple_pinhole:
      c.params = {f, cx, cy};
      break;
    case CameraModel::pinhole:
      c.params = {f, f, cx, cy};
      break;
    case CameraModel::simple_radial:
      c.params = {f, cx, cy, 0};
      break;
    case CameraModel::radial:
      c.params = {f, cx, cy, 0, 0};
      break;
    case CameraModel::opencv:
      c.params = {f, f, cx, cy, 0, 0, 0, 0};
      break;
  }
  return c;
}

static bool two_focals(CameraModel m) { return m == CameraModel::pinhole || m == CameraModel::opencv; }
double Camera::fx() const { return params[0]; }
double Camera::fy() const { return two_focals(model) ? params[1] : params[0]; }
double Camera::cx() const { return two_focals(model) ? params[2] : params[1]; }
double Camera::cy() const { return two_focals(model) ? params[3] : params[2]; }

Vec2 Camera::project(const Vec2& xn) const {
  Vec2 d = distortion(*this).distort(xn);
  return {fx() * d.x() + cx(), fy() * d.y() + cy()};
}

Vec2 Camera::unproject(const Vec2& px) const {
  Vec2 d((px.x() - cx()) / fx(), (px.y() - cy()) / fy());
  return distortion(*this).undistort(d);
}

}  // namespace px::sfm
