#include "geometry/orbit.h"

#include <algorithm>
#include <cmath>

namespace px::geometry {

void robust_centre(const std::vector<Point3f>& pts, Point3f& c, float& r90) {
  std::vector<float> v(pts.size());
  const size_t lo = v.size() / 20, hi = v.size() - 1 - v.size() / 20;
  for (int a = 0; a < 3; ++a) {
    for (size_t i = 0; i < pts.size(); ++i) v[i] = pts[i][a];
    std::nth_element(v.begin(), v.begin() + lo, v.end());
    const float l = v[lo];
    std::nth_element(v.begin(), v.begin() + hi, v.end());
    c[a] = 0.5f * (l + v[hi]);
  }
  for (size_t i = 0; i < pts.size(); ++i)
    v[i] = std::hypot(pts[i][0] - c[0], pts[i][1] - c[1], pts[i][2] - c[2]);
  std::nth_element(v.begin(), v.begin() + v.size() * 9 / 10, v.end());
  r90 = v[v.size() * 9 / 10];
}

float orbit_radius(float r, float fov_deg) {
  return 1.25f * r / std::tan(0.5f * fov_deg * 3.14159265f / 180.f);
}

std::vector<Point3f> orbit_eyes(const Point3f& c, float rad, float elevation_deg, int frames, int up_axis) {
  const float el = elevation_deg * 3.14159265f / 180.f;
  std::vector<Point3f> eyes;
  for (int k = 0; k < frames; ++k) {
    const float a = 6.2831853f * k / frames;
    const float h = rad * std::cos(el), x = h * std::cos(a), s = h * std::sin(a), u = rad * std::sin(el);
    eyes.push_back(up_axis == 2 ? Point3f{c[0] + x, c[1] + s, c[2] + u}
                                : Point3f{c[0] + x, c[1] + u, c[2] + s});
  }
  return eyes;
}

}  // namespace px::geometry
