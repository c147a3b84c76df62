#pragma once
// The viewer's camera: orbit / pan / zoom around a pivot, or fly (WASD +
// mouse look), driven by window events. Pure math (no window), so tests
// drive it with synthetic events.
//
// State: the camera-to-world rotation (columns right, down, forward: OpenCV
// axes), the pivot and the eye's distance to it (eye = pivot - distance *
// forward). Rates, per pixel of mouse motion:
//   orbit (left drag)   kOrbitRadPerPixel about the world up axis (x) and the
//                       camera's right axis (y); the distance is kept;
//   pan (right/middle drag, or shift+left)  the pivot moves with the cursor:
//                       a point at the pivot's depth follows it pixel for pixel;
//   zoom (wheel)        distance *= kZoomPerStep per step towards the pivot;
//   fly                 mouse look about the eye; W/S A/D Q/E move at
//                       fly_speed (world units per second), in update(dt).
#include <array>
#include <cstdint>

#include "splat/renderer.h"

namespace px::view {

inline constexpr float kOrbitRadPerPixel = 0.005f;
inline constexpr float kZoomPerStep = 0.9f;

enum class Mode { orbit, fly };
enum class Button { left, right, middle };
enum class Key { w, a, s, d, q, e, shift };

class CameraControl {
 public:
  using Vec3 = std::array<float, 3>;
  CameraControl();

  // Horizontal field of view (radians) and the world up axis (unit).
  void set_fov(float fov_x) { fov_x_ = fov_x; }
  float fov() const { return fov_x_; }
  void set_up(const Vec3& up);
  // Looks at `target` from `eye`; the pivot is the target. The home for reset().
  void look_at(const Vec3& eye, const Vec3& target, bool as_home = true);
  // Takes a camera's pose and field of view (snap to a dataset camera); the
  // pivot stays at the current distance along its view.
  void set_camera(const splat::Camera& cam);
  void reset();

  // The camera for a w x h image (square pixels, centred principal point).
  splat::Camera camera(int w, int h) const;
  // Focal length in pixels for an image w pixels wide.
  float focal(int w) const;

  // Events (window coordinates in pixels). The width tells pan its scale.
  void button(Button b, bool pressed, bool shift = false);
  void cursor(double x, double y, int w);
  void scroll(double steps);
  void key(Key k, bool pressed);
  // Advances fly motion by dt seconds; true while the camera is moving.
  bool update(double dt);
  // True when an event changed the camera since the last call (then clears).
  bool take_changed();

  Mode mode = Mode::orbit;
  float fly_speed = 1;  // world units per second

  Vec3 eye() const;
  const Vec3& pivot() const { return pivot_; }
  float distance() const { return dist_; }
  Vec3 forward() const { return {rot_[2], rot_[5], rot_[8]}; }
  Vec3 right() const { return {rot_[0], rot_[3], rot_[6]}; }
  Vec3 down() const { return {rot_[1], rot_[4], rot_[7]}; }

 private:
  void rotate(const Vec3& axis, float angle);  // rot_ = R(axis, angle) * rot_
  std::array<float, 9> rot_;                   // camera-to-world, row-major
  Vec3 pivot_ = {0, 0, 0}, up_ = {0, 0, 1};
  float dist_ = 1, fov_x_ = 0.8f;
  // Home (reset).
  std::array<float, 9> home_rot_;
  Vec3 home_pivot_ = {0, 0, 0};
  float home_dist_ = 1, home_fov_ = 0.8f;
  // Drag state.
  bool left_ = false, right_b_ = false, middle_ = false, shift_ = false, have_cursor_ = false;
  double cx_ = 0, cy_ = 0;
  bool keys_[7] = {};
  bool changed_ = true;
};

}  // namespace px::view
