#include "scene/primitives.h"

#include <algorithm>
#include <cmath>

namespace px::scene {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Cells along a length of about `cell` metres, 1 to 256.
int segs(double len, double cell) { return std::max(1, std::min(256, int(std::ceil(len / cell)))); }

}  // namespace

void MeshBuilder::quad(Eigen::Vector3f o, Eigen::Vector3f du, Eigen::Vector3f dv, int nu, int nv) {
  Eigen::Vector3f n = du.cross(dv).normalized();
  uint32_t base = uint32_t(v.size());
  float lu = du.norm(), lv = dv.norm();
  for (int j = 0; j <= nv; ++j)
    for (int i = 0; i <= nu; ++i) {
      float s = float(i) / nu, t = float(j) / nv;
      v.push_back({o + s * du + t * dv, n, {s * lu, t * lv}});
    }
  for (int j = 0; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      uint32_t a = base + j * (nu + 1) + i, b = a + 1, c2 = a + nu + 1, d = c2 + 1;
      idx.insert(idx.end(), {a, b, d, a, d, c2});
    }
}

void make_plane(MeshBuilder& m, double sx, double sy) {
  Eigen::Vector3f o(float(-sx / 2), float(-sy / 2), 0);
  m.quad(o, {float(sx), 0, 0}, {0, float(sy), 0}, segs(sx, 0.25), segs(sy, 0.25));
}

void make_box(MeshBuilder& m, Eigen::Vector3d s) {
  float x = float(s.x() / 2), y = float(s.y() / 2), z = float(s.z() / 2);
  auto q = [&](Eigen::Vector3f o, Eigen::Vector3f du, Eigen::Vector3f dv) {
    m.quad(o, du, dv, segs(du.norm(), 0.25), segs(dv.norm(), 0.25));
  };
  q({-x, -y, z}, {2 * x, 0, 0}, {0, 2 * y, 0});   // top +z
  q({-x, y, -z}, {2 * x, 0, 0}, {0, -2 * y, 0});  // bottom -z
  q({-x, -y, -z}, {2 * x, 0, 0}, {0, 0, 2 * z});  // front -y
  q({x, y, -z}, {-2 * x, 0, 0}, {0, 0, 2 * z});   // back +y
  q({x, -y, -z}, {0, 2 * y, 0}, {0, 0, 2 * z});   // right +x
  q({-x, y, -z}, {0, -2 * y, 0}, {0, 0, 2 * z});  // left -x
}

void make_sphere(MeshBuilder& m, double r, int seg) {
  int nl = seg, nu = 2 * seg;
  uint32_t base = uint32_t(m.v.size());
  for (int j = 0; j <= nl; ++j) {
    double th = kPi * j / nl;  // from the south pole
    for (int i = 0; i <= nu; ++i) {
      double ph = 2 * kPi * i / nu;
      Eigen::Vector3f n(float(std::sin(th) * std::cos(ph)), float(std::sin(th) * std::sin(ph)),
                        float(-std::cos(th)));
      m.v.push_back({n * float(r), n, {float(ph * r), float(th * r)}});
    }
  }
  for (int j = 0; j < nl; ++j)
    for (int i = 0; i < nu; ++i) {
      uint32_t a = base + j * (nu + 1) + i, b = a + 1, c = a + nu + 1, d = c + 1;
      if (j > 0) m.idx.insert(m.idx.end(), {a, b, d});
      if (j < nl - 1) m.idx.insert(m.idx.end(), {a, d, c});
    }
}

void make_cylinder(MeshBuilder& m, double r, double h, int seg) {
  int nh = segs(h, 0.25);
  uint32_t base = uint32_t(m.v.size());
  for (int j = 0; j <= nh; ++j)
    for (int i = 0; i <= seg; ++i) {
      double ph = 2 * kPi * i / seg;
      Eigen::Vector3f n(float(std::cos(ph)), float(std::sin(ph)), 0);
      float z = float(-h / 2 + h * j / nh);
      m.v.push_back(
          {Eigen::Vector3f(n.x() * float(r), n.y() * float(r), z), n, {float(ph * r), float(z + h / 2)}});
    }
  for (int j = 0; j < nh; ++j)
    for (int i = 0; i < seg; ++i) {
      uint32_t a = base + j * (seg + 1) + i, b = a + 1, c = a + seg + 1, d = c + 1;
      m.idx.insert(m.idx.end(), {a, b, d, a, d, c});
    }
  for (int cap = 0; cap < 2; ++cap) {
    float z = float(cap ? h / 2 : -h / 2);
    Eigen::Vector3f n(0, 0, cap ? 1.f : -1.f);
    uint32_t c0 = uint32_t(m.v.size());
    m.v.push_back({{0, 0, z}, n, {0, 0}});
    for (int i = 0; i <= seg; ++i) {
      double ph = 2 * kPi * i / seg;
      float x = float(r * std::cos(ph)), y = float(r * std::sin(ph));
      m.v.push_back({{x, y, z}, n, {x, y}});
    }
    for (int i = 0; i < seg; ++i) {
      uint32_t a = c0 + 1 + i, b = a + 1;
      if (cap) m.idx.insert(m.idx.end(), {c0, a, b});
      else m.idx.insert(m.idx.end(), {c0, b, a});
    }
  }
}

}  // namespace px::scene
