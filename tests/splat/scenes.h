#pragma once
// Small random scenes and cameras for the splat tests.
#include <random>

#include "splat/model.h"
#include "splat/renderer.h"

namespace px::splat::sc {

// N Gaussians in front of the camera at the origin looking down +z.
inline Model random_scene(size_t n, uint32_t degree, uint32_t seed, float scale_lo = -2.6f,
                          float scale_hi = -1.4f) {
  std::mt19937 rng(seed);
  auto U = [&](float a, float b) { return std::uniform_real_distribution<float>(a, b)(rng); };
  Model m;
  m.sh_degree = degree;
  m.resize(n);
  for (size_t i = 0; i < n; ++i) {
    float z = U(2.5f, 5.f);
    m.means[i * 3] = U(-0.45f, 0.45f) * z;
    m.means[i * 3 + 1] = U(-0.3f, 0.3f) * z;
    m.means[i * 3 + 2] = z;
    for (int a = 0; a < 3; ++a) m.scales[i * 3 + a] = U(scale_lo, scale_hi);
    for (int a = 0; a < 4; ++a) m.quats[i * 4 + a] = U(-1.f, 1.f);
    m.quats[i * 4] += 1.5f;
    m.opacities[i] = U(-1.5f, 1.5f);
    for (uint32_t k = 0; k < m.coeffs(); ++k)
      for (int c = 0; c < 3; ++c)
        m.sh[(i * m.coeffs() + k) * 3 + c] = k == 0 ? U(-1.2f, 1.2f) : U(-0.3f, 0.3f);
  }
  return m;
}

// 70 x 45 pixels (not a multiple of the tile), looking down +z.
inline Camera test_camera(int w = 70, int h = 45) {
  Camera c;
  c.fx = c.fy = 0.9f * float(w);
  c.cx = w * 0.5f, c.cy = h * 0.5f;
  c.width = w, c.height = h;
  return c;
}

inline std::vector<double> to_double(const std::vector<float>& v) {
  return std::vector<double>(v.begin(), v.end());
}

}  // namespace px::splat::sc
