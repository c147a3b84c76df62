#include "nerf/synthetic.h"

#include <algorithm>
#include <cmath>
#include <random>

namespace px::nerf {
namespace {
struct Sphere {
  float c[3], r;
};
const Sphere kSpheres[2] = {{{0.45f, 0.5f, 0.45f}, 0.2f}, {{0.62f, 0.58f, 0.66f}, 0.12f}};

void cam_ray(const NerfCamera& cam, float px, float py, float o[3], float d[3]) {
  float xc = (px - cam.cx) / cam.fx, yc = -(py - cam.cy) / cam.fy, zc = -1.f;
  float n = 0;
  for (int r = 0; r < 3; ++r) {
    d[r] = cam.c2w[r * 4] * xc + cam.c2w[r * 4 + 1] * yc + cam.c2w[r * 4 + 2] * zc;
    o[r] = cam.c2w[r * 4 + 3];
    n += d[r] * d[r];
  }
  n = std::sqrt(n);
  for (int r = 0; r < 3; ++r) d[r] /= n;
}
}  // namespace

NerfCamera look_at_camera(const std::array<float, 3>& eye, int width, int height, float fov_x) {
  float f[3], x[3], y[3], z[3];
  float n = 0;
  for (int k = 0; k < 3; ++k) {
    f[k] = 0.5f - eye[k];
    n += f[k] * f[k];
  }
  n = std::sqrt(n);
  for (int k = 0; k < 3; ++k) z[k] = -f[k] / n;
  float up[3] = {0, 0, 1};
  x[0] = up[1] * z[2] - up[2] * z[1];
  x[1] = up[2] * z[0] - up[0] * z[2];
  x[2] = up[0] * z[1] - up[1] * z[0];
  n = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
  for (float& v : x) v /= n;
  y[0] = z[1] * x[2] - z[2] * x[1];
  y[1] = z[2] * x[0] - z[0] * x[2];
  y[2] = z[0] * x[1] - z[1] * x[0];
  NerfCamera c{};
  for (int r = 0; r < 3; ++r) {
    c.c2w[r * 4] = x[r];
    c.c2w[r * 4 + 1] = y[r];
    c.c2w[r * 4 + 2] = z[r];
    c.c2w[r * 4 + 3] = eye[r];
  }
  c.width = uint32_t(width);
  c.height = uint32_t(height);
  c.fx = c.fy = 0.5f * width / std::tan(0.5f * fov_x);
  c.cx = width * 0.5f;
  c.cy = height * 0.5f;
  return c;
}

bool sphere_scene_inside(const std::array<float, 3>& p, float margin) {
  for (const Sphere& s : kSpheres) {
    float d2 = 0;
    for (int k = 0; k < 3; ++k) d2 += (p[k] - s.c[k]) * (p[k] - s.c[k]);
    if (d2 <= (s.r + margin) * (s.r + margin)) return true;
  }
  return false;
}

ImageF render_sphere_scene(const NerfCamera& cam, const std::array<float, 3>& bg) {
  const bool straight = bg[0] < 0;
  ImageF im(int(cam.width), int(cam.height), straight ? 4 : 3);
  const int ss = 2;  // 2x2 supersampling for antialiased edges
  for (uint32_t py = 0; py < cam.height; ++py)
    for (uint32_t px = 0; px < cam.width; ++px) {
      float acc[4] = {0, 0, 0, 0};
      for (int sy = 0; sy < ss; ++sy)
        for (int sx = 0; sx < ss; ++sx) {
          float o[3], d[3];
          cam_ray(cam, px + (sx + 0.5f) / ss, py + (sy + 0.5f) / ss, o, d);
          float best = 1e30f;
          float col[3] = {0, 0, 0};
          for (int si = 0; si < 2; ++si) {
            const Sphere& s = kSpheres[si];
            float oc[3] = {o[0] - s.c[0], o[1] - s.c[1], o[2] - s.c[2]};
            float b = oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2];
            float c = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - s.r * s.r;
            float disc = b * b - c;
            if (disc < 0) continue;
            float t = -b - std::sqrt(disc);
            if (t <= 0 || t >= best) continue;
            best = t;
            for (int k = 0; k < 3; ++k) {
              float nrm = (o[k] + t * d[k] - s.c[k]) / s.r;
              col[k] = si == 0 ? 0.5f + 0.4f * nrm : 0.8f - 0.3f * nrm * (k == 1 ? 1.f : -1.f);
            }
          }
          if (best < 1e30f) {
            for (int k = 0; k < 3; ++k) acc[k] += col[k];
            acc[3] += 1;
          }
        }
      float a = acc[3] / (ss * ss);
      for (int k = 0; k < 3; ++k) {
        float c = acc[3] > 0 ? acc[k] / acc[3] : 0.f;
        im.at(int(px), int(py), k) = straight ? c : c * a + bg[k] * (1 - a);
      }
      if (straight) im.at(int(px), int(py), 3) = a;
    }
  return im;
}

Dataset make_sphere_scene(int n_views, int size, uint32_t seed) {
  Dataset d;
  d.has_alpha = true;
  d.world_to_grid.s = 1.f;  // the scene is built in grid space
  d.world_to_grid.t = {0.f, 0.f, 0.f};
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  uint32_t off = 0;
  for (int i = 0; i < n_views; ++i) {
    // Fibonacci-like spiral over the sphere of radius 1.2 around the centre.
    float zf = 1.f - 2.f * (i + 0.5f) / n_views;
    float phi = 2.399963f * i + 0.3f * u(rng);
    float rr = std::sqrt(std::max(0.f, 1.f - zf * zf));
    std::array<float, 3> eye = {0.5f + 1.2f * rr * std::cos(phi), 0.5f + 1.2f * rr * std::sin(phi),
                                0.5f + 1.2f * zf};
    NerfCamera c = look_at_camera(eye, size, size, 0.9f);
    c.image_offset = off;
    ImageF im = render_sphere_scene(c, {-1.f, 0, 0});
    for (int y = 0; y < size; ++y)
      for (int x = 0; x < size; ++x) {
        auto q = [&](int k) { return uint8_t(std::lround(std::clamp(im.at(x, y, k), 0.f, 1.f) * 255.f)); };
        d.pixels.push_back(pack_rgba(q(0), q(1), q(2), q(3)));
      }
    off += uint32_t(size * size);
    d.cameras.push_back(c);
    d.files.push_back("synthetic_" + std::to_string(i));
  }
  return d;
}

}  // namespace px::nerf
