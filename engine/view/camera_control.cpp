#include "view/camera_control.h"

#include <cmath>

namespace px::view {
namespace {
using Vec3 = CameraControl::Vec3;
Vec3 add(const Vec3& a, const Vec3& b, float s = 1) {
  return {a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]};
}
float dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
Vec3 normalized(const Vec3& a) {
  float n = std::sqrt(dot(a, a));
  return n > 0 ? Vec3{a[0] / n, a[1] / n, a[2] / n} : a;
}
}  // namespace

CameraControl::CameraControl() : rot_{1, 0, 0, 0, 1, 0, 0, 0, 1}, home_rot_{1, 0, 0, 0, 1, 0, 0, 0, 1} {}

void CameraControl::set_up(const Vec3& up) { up_ = normalized(up); }

void CameraControl::look_at(const Vec3& eye, const Vec3& target, bool as_home) {
  Vec3 f = normalized(add(target, eye, -1));
  Vec3 r = cross(f, up_);
  if (dot(r, r) < 1e-12f) r = cross(f, std::fabs(up_[0]) < 0.9f ? Vec3{1, 0, 0} : Vec3{0, 1, 0});
  r = normalized(r);
  Vec3 d = cross(f, r);  // OpenCV down = forward x right
  rot_ = {r[0], d[0], f[0], r[1], d[1], f[1], r[2], d[2], f[2]};
  pivot_ = target;
  dist_ = std::sqrt(dot(add(target, eye, -1), add(target, eye, -1)));
  if (as_home) home_rot_ = rot_, home_pivot_ = pivot_, home_dist_ = dist_, home_fov_ = fov_x_;
  changed_ = true;
}

void CameraControl::set_camera(const splat::Camera& cam) {
  // R is world-to-camera; its transpose is camera-to-world.
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) rot_[r * 3 + c] = cam.R[c * 3 + r];
  const auto e = cam.center();
  pivot_ = add({e[0], e[1], e[2]}, forward(), dist_);
  fov_x_ = 2 * std::atan(0.5f * cam.width / cam.fx);
  changed_ = true;
}

void CameraControl::reset() {
  rot_ = home_rot_, pivot_ = home_pivot_, dist_ = home_dist_, fov_x_ = home_fov_;
  changed_ = true;
}

Vec3 CameraControl::eye() const { return add(pivot_, forward(), -dist_); }

float CameraControl::focal(int w) const { return 0.5f * w / std::tan(0.5f * fov_x_); }

splat::Camera CameraControl::camera(int w, int h) const {
  splat::Camera c;
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) c.R[r * 3 + k] = rot_[k * 3 + r];
  const Vec3 e = eye();
  for (int r = 0; r < 3; ++r) c.t[r] = -(c.R[r * 3] * e[0] + c.R[r * 3 + 1] * e[1] + c.R[r * 3 + 2] * e[2]);
  c.fx = c.fy = focal(w);
  c.cx = 0.5f * w, c.cy = 0.5f * h;
  c.width = w, c.height = h;
  return c;
}

void CameraControl::rotate(const Vec3& axis_in, float a) {
  // Rodrigues: R = I cos a + sin a [k]x + (1 - cos a) k k^T.
  Vec3 k = normalized(axis_in);
  float c = std::cos(a), s = std::sin(a), t = 1 - c;
  float R[9] = {c + t * k[0] * k[0],        t * k[0] * k[1] - s * k[2], t * k[0] * k[2] + s * k[1],
                t * k[0] * k[1] + s * k[2], c + t * k[1] * k[1],        t * k[1] * k[2] - s * k[0],
                t * k[0] * k[2] - s * k[1], t * k[1] * k[2] + s * k[0], c + t * k[2] * k[2]};
  std::array<float, 9> out{};
  for (int r = 0; r < 3; ++r)
    for (int col = 0; col < 3; ++col)
      for (int j = 0; j < 3; ++j) out[r * 3 + col] += R[r * 3 + j] * rot_[j * 3 + col];
  rot_ = out;
}

void CameraControl::button(Button b, bool pressed, bool shift) {
  (b == Button::left ? left_ : b == Button::right ? right_b_ : middle_) = pressed;
  shift_ = shift;
}

void CameraControl::cursor(double x, double y, int w) {
  if (!have_cursor_) cx_ = x, cy_ = y, have_cursor_ = true;
  const float dx = float(x - cx_), dy = float(y - cy_);
  cx_ = x, cy_ = y;
  if (dx == 0 && dy == 0) return;
  const bool pan = right_b_ || middle_ || (left_ && shift_);
  if (pan && mode == Mode::orbit) {
    // The pivot moves against the drag so the scene follows the cursor.
    const float s = dist_ / focal(std::max(1, w));
    pivot_ = add(add(pivot_, right(), -dx * s), down(), -dy * s);
    changed_ = true;
  } else if (left_) {
    const Vec3 e = eye();
    // Dragging right turns the scene right: the camera goes round the other way.
    rotate(up_, -dx * kOrbitRadPerPixel);
    rotate(right(), -dy * kOrbitRadPerPixel);
    // Orbit keeps the pivot, fly keeps the eye.
    if (mode == Mode::fly) pivot_ = add(e, forward(), dist_);
    changed_ = true;
  }
}

void CameraControl::scroll(double steps) {
  if (steps == 0) return;
  if (mode == Mode::fly) {
    pivot_ = add(pivot_, forward(), float(steps) * fly_speed * 0.1f);
  } else {
    dist_ *= std::pow(kZoomPerStep, float(steps));
    dist_ = std::max(dist_, 1e-6f);
  }
  changed_ = true;
}

void CameraControl::key(Key k, bool pressed) { keys_[int(k)] = pressed; }

bool CameraControl::update(double dt) {
  if (mode != Mode::fly) return false;
  Vec3 v = {0, 0, 0};
  auto on = [&](Key k) { return keys_[int(k)] ? 1.f : 0.f; };
  v = add(v, forward(), on(Key::w) - on(Key::s));
  v = add(v, right(), on(Key::d) - on(Key::a));
  v = add(v, up_, on(Key::e) - on(Key::q));
  if (dot(v, v) == 0) return false;
  const float speed = fly_speed * (keys_[int(Key::shift)] ? 4.f : 1.f);
  pivot_ = add(pivot_, normalized(v), speed * float(dt));
  changed_ = true;
  return true;
}

bool CameraControl::take_changed() {
  bool c = changed_;
  changed_ = false;
  return c;
}

}  // namespace px::view
