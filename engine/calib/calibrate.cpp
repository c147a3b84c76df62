#include "calib/calibrate.h"

#include <Eigen/Dense>
#include <algorithm>
#include <array>
#include <cmath>
#include <functional>

#include "core/error.h"
#include "core/log.h"

namespace px::calib {
namespace {

constexpr int kCam = 12;  // fx fy cx cy k1 k2 p1 p2 k3 k4 k5 k6

void pack(const Camera& c, double* p) {
  p[0] = c.k.fx, p[1] = c.k.fy, p[2] = c.k.cx, p[3] = c.k.cy;
  for (int i = 0; i < 8; ++i) p[4 + i] = c.d.c[i];
}
Camera unpack(const double* p, int w, int h) {
  Camera c;
  c.width = w, c.height = h;
  c.k = {p[0], p[1], p[2], p[3]};
  for (int i = 0; i < 8; ++i) c.d.c[i] = p[4 + i];
  return c;
}

// Which of the 12 camera parameters LM may move.
std::array<char, kCam> free_mask(const CalibFlags& f) {
  std::array<char, kCam> m{};
  m.fill(1);
  if (f.fix_aspect) m[1] = 0;  // fy follows fx
  if (f.fix_principal_point) m[2] = m[3] = 0;
  if (f.zero_tangent) m[6] = m[7] = 0;
  if (f.fix_k3) m[8] = 0;
  if (!f.rational) m[9] = m[10] = m[11] = 0;
  return m;
}

void project_view(const Camera& cam, const double* pose, const View& v, double* res) {
  const Mat3 R = geometry::rodrigues(Vec3(pose[0], pose[1], pose[2]));
  const Vec3 t(pose[3], pose[4], pose[5]);
  for (size_t i = 0; i < v.object.size(); ++i) {
    const Vec2 e = cam.project(R * v.object[i] + t) - v.image[i];
    res[2 * i] = e.x(), res[2 * i + 1] = e.y();
  }
}

// Dense Levenberg-Marquardt over shared parameters plus a 6-vector per view.
// Residuals of view v depend only on the shared block and pose v, so each
// pose column is differentiated on its own view alone.
struct Lm {
  std::vector<double> shared;
  std::vector<char> shared_free;
  std::vector<std::array<double, 6>> poses;
  std::vector<int> nres;  // residuals per view
  std::function<void(const std::vector<double>&, const double*, int, double*)> eval;
  std::function<void(std::vector<double>&)> constrain = [](std::vector<double>&) {};

  double residuals(const std::vector<double>& s, const std::vector<std::array<double, 6>>& p,
                   Eigen::VectorXd& r) const {
    int off = 0;
    for (size_t v = 0; v < poses.size(); ++v) {
      eval(s, p[v].data(), int(v), r.data() + off);
      off += nres[v];
    }
    return r.squaredNorm();
  }

  int solve(int max_iter) {
    std::vector<int> sidx;
    for (size_t i = 0; i < shared.size(); ++i)
      if (shared_free[i]) sidx.push_back(int(i));
    const int ns = int(sidx.size()), nv = int(poses.size()), np = ns + 6 * nv;
    int nr = 0;
    std::vector<int> roff(nv);
    for (int v = 0; v < nv; ++v) roff[v] = nr, nr += nres[v];
    Eigen::VectorXd r(nr), r2(nr);
    constrain(shared);
    double cost = residuals(shared, poses, r);
    double lambda = 1e-3;
    Eigen::MatrixXd J(nr, np);
    std::vector<double> rp(nr), rm(nr);
    int it = 0;
    for (; it < max_iter; ++it) {
      J.setZero();
      for (int k = 0; k < ns; ++k) {
        const int i = sidx[k];
        const double h = 1e-6 * std::max(1.0, std::abs(shared[i]));
        std::vector<double> sp = shared, sm = shared;
        sp[i] += h, sm[i] -= h;
        constrain(sp), constrain(sm);
        for (int v = 0; v < nv; ++v) {
          eval(sp, poses[v].data(), v, rp.data());
          eval(sm, poses[v].data(), v, rm.data());
          for (int q = 0; q < nres[v]; ++q) J(roff[v] + q, k) = (rp[q] - rm[q]) / (2 * h);
        }
      }
      for (int v = 0; v < nv; ++v)
        for (int k = 0; k < 6; ++k) {
          const double h = 1e-6 * std::max(1.0, std::abs(poses[v][k]));
          auto pp = poses[v], pm = poses[v];
          pp[k] += h, pm[k] -= h;
          eval(shared, pp.data(), v, rp.data());
          eval(shared, pm.data(), v, rm.data());
          for (int q = 0; q < nres[v]; ++q) J(roff[v] + q, ns + 6 * v + k) = (rp[q] - rm[q]) / (2 * h);
        }
      const Eigen::MatrixXd A = J.transpose() * J;
      const Eigen::VectorXd g = J.transpose() * r;
      bool accepted = false;
      double new_cost = cost;
      Eigen::VectorXd delta;
      while (!accepted && lambda < 1e12) {
        Eigen::MatrixXd Ad = A;
        for (int i = 0; i < np; ++i) Ad(i, i) += lambda * std::max(A(i, i), 1e-12);
        delta = Ad.ldlt().solve(-g);
        std::vector<double> s = shared;
        auto p = poses;
        for (int k = 0; k < ns; ++k) s[sidx[k]] += delta[k];
        for (int v = 0; v < nv; ++v)
          for (int k = 0; k < 6; ++k) p[v][k] += delta[ns + 6 * v + k];
        constrain(s);
        new_cost = residuals(s, p, r2);
        if (std::isfinite(new_cost) && new_cost < cost) {
          accepted = true;
          shared = std::move(s), poses = std::move(p), r = r2;
          lambda = std::max(lambda * 0.2, 1e-12);
        } else {
          lambda *= 10;
        }
      }
      if (!accepted) break;
      const double gain = (cost - new_cost) / std::max(cost, 1e-300);
      cost = new_cost;
      if (gain < 1e-12 || delta.norm() < 1e-12) break;
    }
    return it + 1;
  }
};

// Hartley-normalised DLT.
Mat3 normaliser(const std::vector<Vec2>& p) {
  Vec2 m = Vec2::Zero();
  for (const auto& q : p) m += q;
  m /= double(p.size());
  double d = 0;
  for (const auto& q : p) d += (q - m).norm();
  d = std::max(d / p.size(), 1e-12);
  const double s = std::sqrt(2.0) / d;
  Mat3 N;
  N << s, 0, -s * m.x(), 0, s, -s * m.y(), 0, 0, 1;
  return N;
}

Vec3 median3(std::vector<Vec3> v) {
  Vec3 m;
  for (int k = 0; k < 3; ++k) {
    std::vector<double> c;
    for (const auto& x : v) c.push_back(x[k]);
    std::nth_element(c.begin(), c.begin() + c.size() / 2, c.end());
    m[k] = c[c.size() / 2];
  }
  return m;
}

double rms_of(const std::vector<double>& e) {
  double s = 0;
  for (double x : e) s += x * x;
  return e.empty() ? 0 : std::sqrt(s / e.size());
}

void check_views(const std::vector<View>& views, const char* what) {
  if (views.size() < 3) throw Error(strf("%s: need at least 3 views, got %zu", what, views.size()));
  for (size_t v = 0; v < views.size(); ++v) {
    if (views[v].object.size() != views[v].image.size())
      throw Error(strf("%s: view %zu: %zu board points but %zu image points", what, v, views[v].object.size(),
                       views[v].image.size()));
    if (views[v].object.size() < 4) throw Error(strf("%s: view %zu: needs at least 4 points", what, v));
    for (const auto& X : views[v].object)
      if (X.z() != 0) throw Error(strf("%s: view %zu: board points must have Z = 0", what, v));
  }
}

// Zhang (2000), in coordinates scaled to ~unit size so that B is well conditioned.
bool zhang_intrinsics(const std::vector<Mat3>& Hs, int w, int h, geometry::Intrinsics& out) {
  const double s = 1.0 / std::max(w, h);
  Mat3 N;
  N << s, 0, -0.5 * w * s, 0, s, -0.5 * h * s, 0, 0, 1;
  Eigen::MatrixXd V(2 * Hs.size(), 6);
  auto vij = [](const Mat3& H, int i, int j) {
    Eigen::Matrix<double, 1, 6> v;
    v << H(0, i) * H(0, j), H(0, i) * H(1, j) + H(1, i) * H(0, j), H(1, i) * H(1, j),
        H(2, i) * H(0, j) + H(0, i) * H(2, j), H(2, i) * H(1, j) + H(1, i) * H(2, j), H(2, i) * H(2, j);
    return v;
  };
  for (size_t k = 0; k < Hs.size(); ++k) {
    const Mat3 H = N * Hs[k];
    V.row(2 * k) = vij(H, 0, 1);
    V.row(2 * k + 1) = vij(H, 0, 0) - vij(H, 1, 1);
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(V, Eigen::ComputeFullV);
  Eigen::VectorXd b = svd.matrixV().col(5);
  if (b[0] < 0) b = -b;
  const double B11 = b[0], B12 = b[1], B22 = b[2], B13 = b[3], B23 = b[4], B33 = b[5];
  const double den = B11 * B22 - B12 * B12;
  if (den <= 0 || B11 <= 0) return false;
  const double v0 = (B12 * B13 - B11 * B23) / den;
  const double lam = B33 - (B13 * B13 + v0 * (B12 * B13 - B11 * B23)) / B11;
  if (lam <= 0) return false;
  const double alpha = std::sqrt(lam / B11), beta = std::sqrt(lam * B11 / den);
  const double gamma = -B12 * alpha * alpha * beta / lam;
  const double u0 = gamma * v0 / beta - B13 * alpha * alpha / lam;
  out = {alpha / s, beta / s, u0 / s + 0.5 * w, v0 / s + 0.5 * h};
  return std::isfinite(out.fx) && std::isfinite(out.fy) && out.cx > 0 && out.cx < w && out.cy > 0 &&
         out.cy < h;
}

// OpenCV's initialisation: principal point at the centre, focal lengths from
// the orthogonality of the board axes and of its diagonals.
geometry::Intrinsics centre_intrinsics(const std::vector<Mat3>& Hs, int w, int h) {
  const double cx = (w - 1) * 0.5, cy = (h - 1) * 0.5;
  Mat3 Tinv;
  Tinv << 1, 0, -cx, 0, 1, -cy, 0, 0, 1;
  Eigen::MatrixXd A(2 * Hs.size(), 2);
  Eigen::VectorXd b(2 * Hs.size());
  for (size_t k = 0; k < Hs.size(); ++k) {
    const Mat3 H = Tinv * Hs[k];
    Vec3 h1 = H.col(0), h2 = H.col(1);
    Vec3 d1 = (h1 + h2) * 0.5, d2 = (h1 - h2) * 0.5;
    h1.normalize(), h2.normalize(), d1.normalize(), d2.normalize();
    A.row(2 * k) << h1[0] * h2[0], h1[1] * h2[1];
    b[2 * k] = -h1[2] * h2[2];
    A.row(2 * k + 1) << d1[0] * d2[0], d1[1] * d2[1];
    b[2 * k + 1] = -d1[2] * d2[2];
  }
  const Eigen::Vector2d f = A.colPivHouseholderQr().solve(b);
  return {std::sqrt(std::abs(1 / f[0])), std::sqrt(std::abs(1 / f[1])), cx, cy};
}

}  // namespace

std::vector<Vec3> board_points(int cols, int rows, double square) {
  std::vector<Vec3> p;
  for (int j = 0; j < rows; ++j)
    for (int i = 0; i < cols; ++i) p.emplace_back(i * square, j * square, 0);
  return p;
}

Mat3 find_homography(const std::vector<Vec2>& src, const std::vector<Vec2>& dst) {
  const Mat3 Ns = normaliser(src), Nd = normaliser(dst);
  Eigen::MatrixXd A(2 * src.size(), 9);
  for (size_t i = 0; i < src.size(); ++i) {
    const Vec3 a = Ns * src[i].homogeneous(), b = Nd * dst[i].homogeneous();
    const double x = a.x(), y = a.y(), u = b.x(), v = b.y();
    A.row(2 * i) << x, y, 1, 0, 0, 0, -u * x, -u * y, -u;
    A.row(2 * i + 1) << 0, 0, 0, x, y, 1, -v * x, -v * y, -v;
  }
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::VectorXd h = svd.matrixV().col(8);
  Mat3 H;
  H << h[0], h[1], h[2], h[3], h[4], h[5], h[6], h[7], h[8];
  H = Nd.inverse() * H * Ns;
  return H / H(2, 2);
}

Pose pose_from_homography(const Mat3& K, const Mat3& H) {
  const Mat3 M = K.inverse() * H;
  double lam = 1.0 / M.col(0).norm();
  if (M(2, 2) * lam < 0) lam = -lam;  // board in front of the camera
  const Vec3 r1 = lam * M.col(0), r2 = lam * M.col(1);
  Mat3 Q;
  Q << r1, r2, r1.cross(r2);
  Eigen::JacobiSVD<Mat3> svd(Q, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0) R = -R;
  Pose p;
  p.r = geometry::rodrigues(R);
  p.t = lam * M.col(2);
  return p;
}

std::vector<double> reprojection_errors(const Camera& cam, const Pose& pose, const View& view) {
  std::vector<double> e;
  const Mat3 R = pose.R();
  for (size_t i = 0; i < view.object.size(); ++i)
    e.push_back((cam.project(R * view.object[i] + pose.t) - view.image[i]).norm());
  return e;
}

MonoCalibration calibrate_mono(const std::vector<View>& views, int width, int height,
                               const CalibFlags& flags) {
  check_views(views, "calib mono");
  if (width <= 0 || height <= 0) throw Error("calib mono: image size must be positive");
  std::vector<Mat3> Hs;
  for (const auto& v : views) {
    std::vector<Vec2> obj;
    for (const auto& X : v.object) obj.emplace_back(X.x(), X.y());
    Hs.push_back(find_homography(obj, v.image));
  }
  geometry::Intrinsics k0;
  if (flags.fix_principal_point || !zhang_intrinsics(Hs, width, height, k0)) {
    log::debug("calib mono: using the centred initialisation");
    k0 = centre_intrinsics(Hs, width, height);
  }
  if (flags.fix_aspect) k0.fx = k0.fy = 0.5 * (k0.fx + k0.fy);
  Camera cam;
  cam.width = width, cam.height = height, cam.k = k0;

  Lm lm;
  lm.shared.resize(kCam);
  pack(cam, lm.shared.data());
  const auto mask = free_mask(flags);
  lm.shared_free.assign(mask.begin(), mask.end());
  const double aspect = k0.fx / k0.fy;
  if (flags.fix_aspect) lm.constrain = [aspect](std::vector<double>& s) { s[1] = s[0] / aspect; };
  for (size_t v = 0; v < views.size(); ++v) {
    const Pose p = pose_from_homography(k0.K(), Hs[v]);
    lm.poses.push_back({p.r.x(), p.r.y(), p.r.z(), p.t.x(), p.t.y(), p.t.z()});
    lm.nres.push_back(int(2 * views[v].object.size()));
  }
  lm.eval = [&](const std::vector<double>& s, const double* pose, int v, double* res) {
    project_view(unpack(s.data(), width, height), pose, views[v], res);
  };
  MonoCalibration out;
  out.iterations = lm.solve(flags.max_iterations);
  out.camera = unpack(lm.shared.data(), width, height);
  std::vector<double> all;
  for (size_t v = 0; v < views.size(); ++v) {
    Pose p;
    p.r = Vec3(lm.poses[v][0], lm.poses[v][1], lm.poses[v][2]);
    p.t = Vec3(lm.poses[v][3], lm.poses[v][4], lm.poses[v][5]);
    out.poses.push_back(p);
    const auto e = reprojection_errors(out.camera, p, views[v]);
    out.view_rms.push_back(rms_of(e));
    all.insert(all.end(), e.begin(), e.end());
  }
  out.rms = rms_of(all);
  return out;
}

StereoCalibration calibrate_stereo(const std::vector<View>& left, const std::vector<View>& right,
                                   const MonoCalibration& ml, const MonoCalibration& mr, bool fix_intrinsics,
                                   const CalibFlags& flags) {
  check_views(left, "calib stereo: left");
  check_views(right, "calib stereo: right");
  if (left.size() != right.size() || ml.poses.size() != left.size() || mr.poses.size() != right.size())
    throw Error("calib stereo: left and right need the same views as their mono calibrations");
  for (size_t v = 0; v < left.size(); ++v)
    if (left[v].object.size() != right[v].object.size())
      throw Error(strf("calib stereo: view %zu: left and right see different point counts", v));
  const int n = int(left.size());
  // Initial R, T: per-view medians (as OpenCV), robust to a few poor views.
  std::vector<Vec3> rs, ts;
  for (int v = 0; v < n; ++v) {
    const Mat3 Rv = mr.poses[v].R() * ml.poses[v].R().transpose();
    rs.push_back(geometry::rodrigues(Rv));
    ts.push_back(mr.poses[v].t - Rv * ml.poses[v].t);
  }
  const Vec3 r0 = median3(rs), t0 = median3(ts);

  Lm lm;
  lm.shared.resize(2 * kCam + 6);
  pack(ml.camera, lm.shared.data());
  pack(mr.camera, lm.shared.data() + kCam);
  for (int k = 0; k < 3; ++k) lm.shared[2 * kCam + k] = r0[k], lm.shared[2 * kCam + 3 + k] = t0[k];
  lm.shared_free.assign(lm.shared.size(), 1);
  const auto mask = free_mask(flags);
  for (int k = 0; k < kCam; ++k) lm.shared_free[k] = lm.shared_free[kCam + k] = fix_intrinsics ? 0 : mask[k];
  const double al = ml.camera.k.fx / ml.camera.k.fy, ar = mr.camera.k.fx / mr.camera.k.fy;
  if (flags.fix_aspect && !fix_intrinsics)
    lm.constrain = [al, ar](std::vector<double>& s) { s[1] = s[0] / al, s[kCam + 1] = s[kCam] / ar; };
  for (int v = 0; v < n; ++v) {
    const Pose& p = ml.poses[v];
    lm.poses.push_back({p.r.x(), p.r.y(), p.r.z(), p.t.x(), p.t.y(), p.t.z()});
    lm.nres.push_back(int(4 * left[v].object.size()));
  }
  const int w = ml.camera.width, h = ml.camera.height;
  lm.eval = [&](const std::vector<double>& s, const double* pose, int v, double* res) {
    project_view(unpack(s.data(), w, h), pose, left[v], res);
    const Mat3 R = geometry::rodrigues(Vec3(s[2 * kCam], s[2 * kCam + 1], s[2 * kCam + 2]));
    const Vec3 T(s[2 * kCam + 3], s[2 * kCam + 4], s[2 * kCam + 5]);
    const Mat3 Rl = geometry::rodrigues(Vec3(pose[0], pose[1], pose[2]));
    const Vec3 tl(pose[3], pose[4], pose[5]);
    const Vec3 rr = geometry::rodrigues(Mat3(R * Rl)), tr = R * tl + T;
    const double pr[6] = {rr.x(), rr.y(), rr.z(), tr.x(), tr.y(), tr.z()};
    project_view(unpack(s.data() + kCam, w, h), pr, right[v], res + 2 * left[v].object.size());
  };
  StereoCalibration out;
  out.iterations = lm.solve(flags.max_iterations);
  out.left = unpack(lm.shared.data(), w, h);
  out.right = unpack(lm.shared.data() + kCam, w, h);
  out.R = geometry::rodrigues(Vec3(lm.shared[2 * kCam], lm.shared[2 * kCam + 1], lm.shared[2 * kCam + 2]));
  out.T = Vec3(lm.shared[2 * kCam + 3], lm.shared[2 * kCam + 4], lm.shared[2 * kCam + 5]);
  Mat3 Tx;
  Tx << 0, -out.T.z(), out.T.y(), out.T.z(), 0, -out.T.x(), -out.T.y(), out.T.x(), 0;
  out.E = Tx * out.R;
  out.F = out.right.k.K().inverse().transpose() * out.E * out.left.k.K().inverse();
  if (std::abs(out.F(2, 2)) > 1e-12) out.F /= out.F(2, 2);
  std::vector<double> all;
  for (int v = 0; v < n; ++v) {
    Pose pl;
    pl.r = Vec3(lm.poses[v][0], lm.poses[v][1], lm.poses[v][2]);
    pl.t = Vec3(lm.poses[v][3], lm.poses[v][4], lm.poses[v][5]);
    Pose pr;
    pr.r = geometry::rodrigues(Mat3(out.R * pl.R()));
    pr.t = out.R * pl.t + out.T;
    out.poses.push_back(pl);
    const auto el = reprojection_errors(out.left, pl, left[v]);
    const auto er = reprojection_errors(out.right, pr, right[v]);
    out.view_rms_left.push_back(rms_of(el));
    out.view_rms_right.push_back(rms_of(er));
    std::vector<double> both = el;
    both.insert(both.end(), er.begin(), er.end());
    out.view_rms.push_back(rms_of(both));
    all.insert(all.end(), both.begin(), both.end());
  }
  out.rms = rms_of(all);
  return out;
}

}  // namespace px::calib
