#pragma once
// A plain CPU reference renderer in double precision, written from the 3DGS
// equations independently of the kernels: per-Gaussian projection, then per
// pixel the Gaussians whose tile rectangle covers the pixel's tile, sorted by
// depth and blended front to back with the same rules.
#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <vector>

#include "splat/model.h"
#include "splat/renderer.h"

namespace px::splat::ref {

struct Proj {
  bool visible = false;
  double x, y, depth, op, A, B, C, rx, ry;
  double rgb[3];
  int lo[2], hi[2];
};

inline void basis(const double d[3], int deg, double b[16]) {
  const double C0 = 0.28209479177387814, C1 = 0.4886025119029199;
  const double C2[5] = {1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792,
                        0.5462742152960396};
  const double C3[7] = {-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
                        -0.4570457994644658, 1.445305721320277, -0.5900435899266435};
  std::fill(b, b + 16, 0.0);
  b[0] = C0;
  if (deg < 1) return;
  double x = d[0], y = d[1], z = d[2];
  b[1] = -C1 * y, b[2] = C1 * z, b[3] = -C1 * x;
  if (deg < 2) return;
  double xx = x * x, yy = y * y, zz = z * z;
  b[4] = C2[0] * x * y, b[5] = C2[1] * y * z, b[6] = C2[2] * (2 * zz - xx - yy), b[7] = C2[3] * x * z,
  b[8] = C2[4] * (xx - yy);
  if (deg < 3) return;
  b[9] = C3[0] * y * (3 * xx - yy), b[10] = C3[1] * x * y * z, b[11] = C3[2] * y * (4 * zz - xx - yy);
  b[12] = C3[3] * z * (2 * zz - 3 * xx - 3 * yy), b[13] = C3[4] * x * (4 * zz - xx - yy);
  b[14] = C3[5] * z * (xx - yy), b[15] = C3[6] * x * (xx - 3 * yy);
}

// params in the flat layout (double), N Gaussians with K coefficients.
inline std::vector<Proj> project(const std::vector<double>& P, size_t N, int K, const Camera& cam,
                                 const RenderOptions& o) {
  std::vector<Proj> out(N);
  const double* means = P.data();
  const double* scales = means + 3 * N;
  const double* quats = scales + 3 * N;
  const double* opac = quats + 4 * N;
  const double* sh = opac + N;
  double R[9], t[3];
  for (int i = 0; i < 9; ++i) R[i] = cam.R[i];
  for (int i = 0; i < 3; ++i) t[i] = cam.t[i];
  auto cc = cam.center();
  int tiles_x = (cam.width + 15) / 16, tiles_y = (cam.height + 15) / 16;
  double limx = 1.3 * 0.5 * cam.width / double(cam.fx), limy = 1.3 * 0.5 * cam.height / double(cam.fy);
  int deg = int(std::min<uint32_t>(o.sh_degree, uint32_t(std::lround(std::sqrt(double(K)))) - 1));
  for (size_t g = 0; g < N; ++g) {
    Proj& p = out[g];
    const double* m = means + 3 * g;
    double c[3];
    for (int r = 0; r < 3; ++r) c[r] = R[r * 3] * m[0] + R[r * 3 + 1] * m[1] + R[r * 3 + 2] * m[2] + t[r];
    if (!(c[2] > 0.01)) continue;
    const double* q = quats + 4 * g;
    double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    double w = q[0] / qn, x = q[1] / qn, y = q[2] / qn, z = q[3] / qn;
    double Rq[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                    2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    double s[3] = {std::exp(scales[3 * g]), std::exp(scales[3 * g + 1]), std::exp(scales[3 * g + 2])};
    double S3[9] = {};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) S3[i * 3 + j] += Rq[i * 3 + k] * s[k] * s[k] * Rq[j * 3 + k];
    double iz = 1 / c[2];
    double tx = std::clamp(c[0] * iz, -limx, limx) * c[2], ty = std::clamp(c[1] * iz, -limy, limy) * c[2];
    double J[6] = {cam.fx * iz, 0, -cam.fx * tx * iz * iz, 0, cam.fy * iz, -cam.fy * ty * iz * iz};
    double T[6] = {};
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k) T[i * 3 + j] += J[i * 3 + k] * R[k * 3 + j];
    double S2[4] = {};
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j)
        for (int k = 0; k < 3; ++k)
          for (int l = 0; l < 3; ++l) S2[i * 2 + j] += T[i * 3 + k] * S3[k * 3 + l] * T[j * 3 + l];
    double a = S2[0], b = S2[1], cc2 = S2[3];
    double det0 = a * cc2 - b * b;
    a += 0.3, cc2 += 0.3;
    double det = a * cc2 - b * b;
    if (!(det > 0)) continue;
    double comp = o.antialiased ? std::sqrt(std::max(det0 / det, 0.0)) : 1.0;
    double mid = 0.5 * (a + cc2);
    double lam = mid + std::sqrt(std::max(0.1, mid * mid - det));
    p.op = comp / (1 + std::exp(-opac[g]));
    // The extents are a discrete choice (splat_extent): taken in float like
    // the kernel so rectangles agree. Outside them alpha < 1/255.
    float tau = 2.f * std::log(255.f * float(p.op));
    float r3 = std::ceil(3.f * std::sqrt(float(lam)));
    p.rx = tau > 0 ? std::min(r3, std::ceil(std::sqrt(tau * float(a)))) : 0;
    p.ry = tau > 0 ? std::min(r3, std::ceil(std::sqrt(tau * float(cc2)))) : 0;
    p.x = cam.fx * c[0] * iz + cam.cx;
    p.y = cam.fy * c[1] * iz + cam.cy;
    p.lo[0] = std::clamp(int(std::floor(float((p.x - p.rx) / 16))), 0, tiles_x);
    p.lo[1] = std::clamp(int(std::floor(float((p.y - p.ry) / 16))), 0, tiles_y);
    p.hi[0] = std::max(p.lo[0], std::clamp(int(std::ceil(float((p.x + p.rx) / 16))), 0, tiles_x));
    p.hi[1] = std::max(p.lo[1], std::clamp(int(std::ceil(float((p.y + p.ry) / 16))), 0, tiles_y));
    if ((p.hi[0] - p.lo[0]) * (p.hi[1] - p.lo[1]) == 0) continue;
    p.visible = true;
    p.depth = c[2];
    p.A = cc2 / det, p.B = -b / det, p.C = a / det;
    double d[3] = {m[0] - cc[0], m[1] - cc[1], m[2] - cc[2]};
    double dl = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    for (double& v : d) v /= dl;
    double bs[16];
    basis(d, deg, bs);
    int nk = std::min((deg + 1) * (deg + 1), K);
    for (int ch = 0; ch < 3; ++ch) {
      double v = 0.5;
      for (int k = 0; k < nk; ++k) v += bs[k] * sh[(g * K + k) * 3 + ch];
      p.rgb[ch] = std::max(v, 0.0);
    }
  }
  return out;
}

struct Image4 {
  int w, h;
  std::vector<double> rgba, depth;
};

inline Image4 render(const std::vector<double>& P, size_t N, int K, const Camera& cam,
                     const RenderOptions& o) {
  auto pr = project(P, N, K, cam, o);
  std::vector<size_t> order(N);
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return float(pr[a].depth) < float(pr[b].depth);  // the kernel sorts float depths
  });
  Image4 im{cam.width, cam.height, std::vector<double>(size_t(cam.width) * cam.height * 4),
            std::vector<double>(size_t(cam.width) * cam.height)};
  for (int py = 0; py < cam.height; ++py)
    for (int px = 0; px < cam.width; ++px) {
      int tx = px / 16, ty = py / 16;
      double T = 1, C[3] = {0, 0, 0}, D = 0;
      for (size_t g : order) {
        const Proj& p = pr[g];
        if (!p.visible || tx < p.lo[0] || tx >= p.hi[0] || ty < p.lo[1] || ty >= p.hi[1]) continue;
        double dx = p.x - (px + 0.5), dy = p.y - (py + 0.5);
        double power = -0.5 * (p.A * dx * dx + p.C * dy * dy) - p.B * dx * dy;
        if (power > 0) continue;
        double alpha = std::min(0.99, p.op * std::exp(power));
        if (alpha < 1.0 / 255.0) continue;
        double nT = T * (1 - alpha);
        if (nT < 1e-4) break;
        for (int c = 0; c < 3; ++c) C[c] += p.rgb[c] * alpha * T;
        D += p.depth * alpha * T;
        T = nT;
      }
      size_t i = size_t(py) * cam.width + px;
      for (int c = 0; c < 3; ++c) im.rgba[i * 4 + c] = C[c] + T * o.background[c];
      im.rgba[i * 4 + 3] = 1 - T;
      im.depth[i] = D;
    }
  return im;
}

}  // namespace px::splat::ref
