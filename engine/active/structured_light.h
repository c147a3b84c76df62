#pragma once
// Structured light: N-step phase shifting with Gray-code unwrapping.
//
// Pattern n (n = 0..N-1) at projector column x (pixel centre):
//   I_n(x) = offset + amplitude * cos(2 pi x / period + 2 pi n / N)
// Gray pattern b (MSB first) shows bit b of gray(floor(2 x / period)): the
// code counts half periods, so unwrapping tolerates a code error of one
// half period at every code transition (see docs/active.md).
#include <vector>

#include "core/image.h"
#include "geometry/camera.h"

namespace px::active {

struct PatternOptions {
  int width = 1024, height = 768;  // projector resolution
  int steps = 4;                   // N >= 3 phase shifts
  double period = 32;              // projector pixels per fringe
  float offset = 0.5f, amplitude = 0.5f;
  // Gray bits: enough to number every half period across the width.
  int gray_bits() const;
  void check() const;
};

// steps phase images then gray_bits() Gray images, all W x H x 1 in [0, 1].
std::vector<ImageF> make_patterns(const PatternOptions& opt);

struct Decoded {
  ImageF wrapped;     // [0, 2 pi)
  ImageF unwrapped;   // absolute phase 2 pi x / period; NaN where invalid
  ImageF modulation;  // B: fringe amplitude seen by the camera (confidence)
  ImageF offset;      // A: mean brightness (also the Gray threshold)
};

struct DecodeOptions {
  int steps = 4;
  double period = 32;
  int gray_bits = 0;             // 0: no unwrapping (unwrapped = wrapped)
  float min_modulation = 0.02f;  // below this a pixel is invalid (NaN)
  void check() const;
};

// captures: steps phase images, then gray_bits Gray images, same size, 1 channel.
Decoded decode(const std::vector<ImageF>& captures, const DecodeOptions& opt);

// Unwrapped phase -> projector column x_p = phase * period / (2 pi).
inline double phase_to_column(double phase, double period) { return phase * period / (2 * M_PI); }

// Projector modelled as an inverse camera: x_proj = R x_cam + T. Without
// projector distortion a column u_p is a plane through the projector centre,
// and intersecting it with each pixel's camera ray gives depth (camera Z).
// With distortion a column is curved: the camera ray's epipolar line in the
// projector's undistorted image is searched (Newton) for the point whose
// distorted column is u_p, and that point's plane gives the depth. Lens
// distortion of the camera is removed first. NaN where undefined.
struct ProjectorCamera {
  geometry::Camera camera;
  geometry::Intrinsics projector;
  geometry::Distortion projector_distortion;  // OpenCV model, as the camera's
  geometry::Mat3 R = geometry::Mat3::Identity();
  geometry::Vec3 T = geometry::Vec3::Zero();
};
ImageF depth_from_phase(const ImageF& unwrapped, double period, const ProjectorCamera& rig);
// Depth along camera ray (x, y, 1) of the point on projector column `col`
// (pixels); NaN where the ray is parallel to the columns or behind a camera.
double triangulate_column(const geometry::Vec3& ray, double col, const ProjectorCamera& rig);

// Reference-plane phase-to-height (Takeda): camera and projector at distance
// L from a reference plane, projector offset d along the fringe axis, fringe
// frequency f0 (fringes per length unit) on the plane:
//   h = L * dphi / (dphi - 2 pi f0 d),  dphi = phi_object - phi_reference.
struct ReferencePlane {
  double L = 1, d = 0.1, f0 = 10;
};
ImageF height_from_phase(const ImageF& object, const ImageF& reference, const ReferencePlane& geo);

}  // namespace px::active
