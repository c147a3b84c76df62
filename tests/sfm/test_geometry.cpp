// Geometric solvers, LO-RANSAC, two-view classification and absolute pose on
// synthetic scenes (exact, and with 1 px noise and 30 % outliers).
#include <Eigen/LU>
#include <catch2/catch.hpp>
#include <cmath>
#include <random>

#include "core/error.h"
#include "sfm/absolute_pose.h"
#include "sfm/ransac.h"
#include "sfm/solvers.h"
#include "sfm/two_view.h"

using namespace px::sfm;

namespace {

constexpr double kDeg = M_PI / 180;

double rotation_error_deg(const Mat3& a, const Mat3& b) {
  return Eigen::AngleAxisd(a * b.transpose()).angle() / kDeg;
}
double angle_deg(const Vec3& a, const Vec3& b) { return std::atan2(a.cross(b).norm(), a.dot(b)) / kDeg; }

// Distance between two matrices up to scale and sign.
double projective_distance(const Mat3& a, const Mat3& b) {
  const Mat3 an = a.normalized(), bn = b.normalized();
  return std::min((an - bn).norm(), (an + bn).norm());
}

Pose make_pose(const Vec3& axis, double deg, const Vec3& centre) {
  Pose p;
  p.q = Eigen::Quaterniond(Eigen::AngleAxisd(deg * kDeg, axis.normalized()));
  p.t = -(p.q * centre);
  return p;
}

Camera test_camera(bool prior_focal = true) {
  Camera c = Camera::make(CameraModel::pinhole, 640, 480, 500);
  c.prior_focal = prior_focal;
  return c;
}

Mat3 K_of(const Camera& c) {
  Mat3 K;
  K << c.fx(), 0, c.cx(), 0, c.fy(), c.cy(), 0, 0, 1;
  return K;
}

std::vector<Vec3> random_points(std::mt19937& rng, int n, bool planar = false) {
  std::uniform_real_distribution<double> u(-2, 2), z(4, 8);
  std::vector<Vec3> pts;
  for (int i = 0; i < n; ++i) {
    const double x = u(rng), y = u(rng);
    // The plane 0.2 x + 0.1 y + z = 6 (normal towards the cameras).
    pts.emplace_back(x, y, planar ? 6 - 0.2 * x - 0.1 * y : z(rng));
  }
  return pts;
}

// Pixels of `pts` seen by `cam` at `pose`, with Gaussian noise.
std::vector<Vec2> observe(const Camera& cam, const Pose& pose, const std::vector<Vec3>& pts,
                          std::mt19937& rng, double noise) {
  std::normal_distribution<double> g(0, noise);
  std::vector<Vec2> px;
  for (const Vec3& X : pts) {
    px.push_back(cam.project(pose.apply(X).hnormalized()));
    if (noise > 0) px.back() += Vec2(g(rng), g(rng));
  }
  return px;
}

// Replaces a fraction of image-2 observations by random pixels; returns the outlier mask.
std::vector<char> corrupt(std::vector<Vec2>& px, double fraction, std::mt19937& rng) {
  std::uniform_real_distribution<double> ux(0, 640), uy(0, 480), u01(0, 1);
  std::vector<char> outlier(px.size(), 0);
  for (size_t i = 0; i < px.size(); ++i)
    if (u01(rng) < fraction) px[i] = Vec2(ux(rng), uy(rng)), outlier[i] = 1;
  return outlier;
}

std::vector<Match> identity_matches(size_t n) {
  std::vector<Match> m;
  for (uint32_t i = 0; i < n; ++i) m.push_back({i, i});
  return m;
}

std::vector<Vec2> normalised(const Camera& c, const std::vector<Vec2>& px) {
  std::vector<Vec2> x;
  for (auto& p : px) x.push_back(c.unproject(p));
  return x;
}

const Pose kPose2 = make_pose(Vec3(0.2, 1, 0.1), 8, Vec3(1, 0.2, -0.1));

}  // namespace

TEST_CASE("sfm five-point essential matrix contains the true E") {
  std::mt19937 rng(3);
  const Camera cam = test_camera();
  const Mat3 E_true = essential_from_pose(kPose2);
  for (int trial = 0; trial < 20; ++trial) {
    const auto pts = random_points(rng, 8);
    const auto x1 = normalised(cam, observe(cam, Pose(), pts, rng, 0));
    const auto x2 = normalised(cam, observe(cam, kPose2, pts, rng, 0));
    for (size_t n : {5, 8}) {
      const auto Es = essential_5pt(std::span(x1).first(n), std::span(x2).first(n));
      REQUIRE(!Es.empty());
      CHECK(Es.size() <= 10);
      double best = 1e9;
      for (const Mat3& E : Es) {
        best = std::min(best, projective_distance(E, E_true));
        // Every solution is an essential matrix; from a minimal sample, consistent with it.
        CHECK(std::abs(E.determinant()) < 1e-8);
        CHECK((2 * E * E.transpose() * E - (E * E.transpose()).trace() * E).cwiseAbs().maxCoeff() < 1e-8);
        for (size_t i = 0; i < n && n == 5; ++i) CHECK(sampson_error2(E, x1[i], x2[i]) < 1e-16);
      }
      CHECK(best < 1e-7);
    }
  }
}

TEST_CASE("sfm pose from E: the cheiral decomposition is the true pose") {
  std::mt19937 rng(4);
  const Camera cam = test_camera();
  const auto pts = random_points(rng, 30);
  const auto x1 = normalised(cam, observe(cam, Pose(), pts, rng, 0));
  const auto x2 = normalised(cam, observe(cam, kPose2, pts, rng, 0));
  const auto cands = decompose_essential(essential_from_pose(kPose2));
  REQUIRE(cands.size() == 4);
  std::vector<Vec3> points;
  const auto pose = choose_by_cheirality(cands, x1, x2, &points);
  REQUIRE(pose);
  CHECK(rotation_error_deg(pose->R(), kPose2.R()) < 1e-6);
  CHECK(angle_deg(pose->t, kPose2.t) < 1e-6);
  CHECK(std::abs(pose->t.norm() - 1) < 1e-12);
  REQUIRE(points.size() == pts.size());
  // Up to the unknown scale |t_true|.
  CHECK((points[0] * kPose2.t.norm() - pts[0]).norm() < 1e-6);
}

TEST_CASE("sfm fundamental matrix: seven-point exact, eight-point with noise") {
  std::mt19937 rng(5);
  const Camera cam = test_camera();
  const Mat3 Kinv = K_of(cam).inverse();
  const Mat3 F_true = Kinv.transpose() * essential_from_pose(kPose2) * Kinv;
  const auto pts = random_points(rng, 100);
  const auto p1 = observe(cam, Pose(), pts, rng, 0), p2 = observe(cam, kPose2, pts, rng, 0);
  const auto Fs = fundamental_7pt(std::span(p1).first(7), std::span(p2).first(7));
  REQUIRE(!Fs.empty());
  CHECK(Fs.size() <= 3);
  double best = 1e9;
  for (const Mat3& F : Fs) best = std::min(best, projective_distance(F, F_true));
  CHECK(best < 1e-6);

  const auto F8 = fundamental_8pt(p1, p2);
  REQUIRE(F8);
  CHECK(projective_distance(*F8, F_true) < 1e-6);

  const auto q1 = observe(cam, Pose(), pts, rng, 1), q2 = observe(cam, kPose2, pts, rng, 1);
  const auto Fn = fundamental_8pt(q1, q2);
  REQUIRE(Fn);
  Eigen::JacobiSVD<Mat3> svd(*Fn);
  CHECK(svd.singularValues()[2] < 1e-12 * svd.singularValues()[0]);  // rank 2
  double sum = 0;
  for (size_t i = 0; i < pts.size(); ++i) sum += sampson_error2(*Fn, q1[i], q2[i]);
  CHECK(std::sqrt(sum / pts.size()) < 1.0);  // ~ noise / sqrt(2) per image
}

TEST_CASE("sfm homography of a plane and its decomposition") {
  std::mt19937 rng(6);
  const Camera cam = test_camera();
  const auto pts = random_points(rng, 50, true);
  const auto p1 = observe(cam, Pose(), pts, rng, 0), p2 = observe(cam, kPose2, pts, rng, 0);
  // The plane n . X = d in camera 1: n = (0.2, 0.1, 1) / |.|, d = 6 / |.|.
  const Vec3 n = Vec3(0.2, 0.1, 1).normalized();
  const double d = 6 / Vec3(0.2, 0.1, 1).norm();
  const Mat3 Hn_true = kPose2.R() + kPose2.t * n.transpose() / d;
  const Mat3 K = K_of(cam), H_true = K * Hn_true * K.inverse();

  const auto H4 = homography_dlt(std::span(p1).first(4), std::span(p2).first(4));
  REQUIRE(H4);
  CHECK(projective_distance(*H4, H_true) < 1e-8);

  const auto q2 = observe(cam, kPose2, pts, rng, 1);
  const auto Hn = homography_dlt(p1, q2);
  REQUIRE(Hn);
  double sum = 0;
  for (size_t i = 0; i < pts.size(); ++i) sum += homography_error2(*Hn, p1[i], q2[i]);
  CHECK(std::sqrt(sum / pts.size()) < 1.5);

  // Four candidates; one is (R, t / d).
  const auto cands = decompose_homography(Hn_true);
  REQUIRE(cands.size() == 4);
  bool found = false;
  for (const Pose& c : cands)
    found |= rotation_error_deg(c.R(), kPose2.R()) < 1e-6 && (c.t - kPose2.t / d).norm() < 1e-8;
  CHECK(found);
  // A rotation decomposes into itself, without translation.
  const auto rot = decompose_homography(-3.0 * kPose2.R());
  REQUIRE(rot.size() == 1);
  CHECK(rot[0].t.norm() == 0);
  CHECK(rotation_error_deg(rot[0].R(), kPose2.R()) < 1e-9);
}

TEST_CASE("sfm triangulation from two and three views, angle and cheirality checks") {
  std::mt19937 rng(7);
  const Camera cam = test_camera();
  const Pose p3 = make_pose(Vec3(1, 0, 0), -5, Vec3(-0.8, 0.5, 0.3));
  const std::vector<Mat34> P = {pose_matrix(Pose()), pose_matrix(kPose2), pose_matrix(p3)};
  for (const Vec3& X : random_points(rng, 10)) {
    std::vector<Vec2> x;
    for (const Pose& p : {Pose(), kPose2, p3}) x.push_back(p.apply(X).hnormalized());
    const auto X2 = triangulate(std::span(P).first(2), std::span(x).first(2));
    const auto X3 = triangulate(P, x);
    REQUIRE(X2);
    REQUIRE(X3);
    CHECK((*X2 - X).norm() < 1e-9);
    CHECK((*X3 - X).norm() < 1e-9);
    CHECK(check_triangulation(X, P, 1 * kDeg));
    CHECK_FALSE(check_triangulation(X, P, 60 * kDeg));
    CHECK_FALSE(check_triangulation(-X, P, 1 * kDeg));  // behind the cameras
  }
  CHECK(triangulation_angle(Vec3::Zero(), Vec3(2, 0, 0), Vec3(1, 0, 1)) == Approx(M_PI / 2));
  // Two views from the same centre: no point.
  const std::vector<Mat34> same = {pose_matrix(Pose()), pose_matrix(Pose())};
  const std::vector<Vec2> xs = {Vec2(0.1, 0.2), Vec2(0.1, 0.2)};
  CHECK_FALSE(triangulate(same, xs));
  CHECK_FALSE(triangulate(std::span(same).first(1), std::span(xs).first(1)));
}

TEST_CASE("sfm P3P recovers the pose from exact data; collinear points fail") {
  std::mt19937 rng(8);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 50; ++trial) {
    const Pose truth =
        make_pose(Vec3(u(rng), u(rng), u(rng)), 40 * u(rng), Vec3(u(rng), u(rng), -3 + u(rng)));
    std::vector<Vec3> world, bearings;
    for (int i = 0; i < 3; ++i) {
      const Vec3 Xc(u(rng), u(rng), 4 + u(rng));  // in front of the camera
      world.push_back(truth.q.conjugate() * (Xc - truth.t));
      bearings.push_back(Xc * 2.5);  // any length
    }
    const auto sols = p3p(bearings, world);
    REQUIRE(!sols.empty());
    CHECK(sols.size() <= 4);
    double best = 1e9;
    for (const Pose& s : sols)
      best = std::min(best, rotation_error_deg(s.R(), truth.R()) + (s.t - truth.t).norm());
    CHECK(best < 1e-6);
  }
  const std::vector<Vec3> line = {Vec3(0, 0, 5), Vec3(1, 0, 5), Vec3(2, 0, 5)};
  CHECK(p3p(line, line).empty());
}

TEST_CASE("sfm EPnP: exact without noise, bounded with noise, planar and too few points fail") {
  std::mt19937 rng(21);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> noise(0, 1.0 / 1000);  // 1 px at f = 1000
  for (int trial = 0; trial < 30; ++trial) {
    const Pose truth =
        make_pose(Vec3(u(rng), u(rng), u(rng)), 60 * u(rng), Vec3(u(rng), u(rng), -3 + u(rng)));
    const size_t n = size_t(4 + trial * 3);
    std::vector<Vec3> world;
    std::vector<Vec2> exact, noisy;
    for (size_t i = 0; i < n; ++i) {
      const Vec3 Xc(2 * u(rng), 2 * u(rng), 6 + 2 * u(rng));
      world.push_back(truth.q.conjugate() * (Xc - truth.t));
      exact.push_back(Xc.hnormalized());
      noisy.push_back(exact.back() + Vec2(noise(rng), noise(rng)));
    }
    INFO("trial " << trial << ", " << n << " points");
    const auto e = epnp(exact, world);
    REQUIRE(e);
    CHECK(rotation_error_deg(e->R(), truth.R()) < 1e-6);
    CHECK((e->t - truth.t).norm() < 1e-6);
    if (n >= 20) {
      const auto p = epnp(noisy, world);
      REQUIRE(p);
      CHECK(rotation_error_deg(p->R(), truth.R()) < 1.0);
      CHECK((p->center() - truth.center()).norm() < 0.05 * truth.center().norm() + 0.05);
    }
  }
  std::vector<Vec3> plane;
  std::vector<Vec2> x;
  for (int i = 0; i < 10; ++i) plane.emplace_back(i % 3, i / 3, 5), x.push_back(plane.back().hnormalized());
  CHECK_FALSE(epnp(x, plane));
  CHECK_FALSE(epnp(std::span(x).first(3), std::span(plane).first(3)));
}

TEST_CASE("sfm LM refinements converge to the true absolute and relative poses") {
  std::mt19937 rng(9);
  const Camera cam = test_camera();
  const auto pts = random_points(rng, 40);
  const auto x1 = normalised(cam, observe(cam, Pose(), pts, rng, 0));
  const auto x2 = normalised(cam, observe(cam, kPose2, pts, rng, 0));
  Pose start = kPose2;
  start.q = Eigen::Quaterniond(Eigen::AngleAxisd(3 * kDeg, Vec3(1, 1, 0).normalized())) * start.q;
  start.t += Vec3(0.2, -0.1, 0.1);

  const Pose abs = refine_absolute_pose(start, x2, pts);
  CHECK(rotation_error_deg(abs.R(), kPose2.R()) < 1e-7);
  CHECK((abs.t - kPose2.t).norm() < 1e-7);

  const Pose rel = refine_relative_pose(start, x1, x2);
  CHECK(rotation_error_deg(rel.R(), kPose2.R()) < 1e-6);
  CHECK(angle_deg(rel.t, kPose2.t) < 1e-6);
  CHECK(std::abs(rel.t.norm() - 1) < 1e-12);
}

namespace {
// y = a x + b on 2D points, for testing RANSAC itself.
struct LineEstimator {
  using Model = Eigen::Vector2d;
  static constexpr size_t kMinSample = 2;
  std::span<const Vec2> p;
  size_t size() const { return p.size(); }
  void minimal(std::span<const size_t> s, std::vector<Model>& out) const {
    const Vec2 a = p[s[0]], b = p[s[1]];
    out.clear();
    if (a.x() == b.x()) return;
    const double slope = (b.y() - a.y()) / (b.x() - a.x());
    out.emplace_back(slope, a.y() - slope * a.x());
  }
  bool refine(const std::vector<size_t>& inl, Model& m) const {
    Eigen::MatrixXd A(inl.size(), 2);
    Eigen::VectorXd y(inl.size());
    for (size_t k = 0; k < inl.size(); ++k) {
      A.row(k) << p[inl[k]].x(), 1;
      y[k] = p[inl[k]].y();
    }
    m = A.colPivHouseholderQr().solve(y);
    return true;
  }
  double residual2(size_t i, const Model& m) const {
    const double r = p[i].y() - (m[0] * p[i].x() + m[1]);
    return r * r;
  }
};
}  // namespace

TEST_CASE("sfm LO-RANSAC: robust, deterministic per seed, adaptive, options checked") {
  std::mt19937 rng(10);
  std::uniform_real_distribution<double> u(0, 10), out(-50, 50);
  std::normal_distribution<double> g(0, 0.1);
  std::vector<Vec2> p;
  std::vector<char> outlier;
  for (int i = 0; i < 200; ++i) {
    const double x = u(rng);
    const bool o = i % 10 < 3;
    p.emplace_back(x, o ? out(rng) : 2 * x + 1 + g(rng));
    outlier.push_back(o);
  }
  RansacOptions o;
  o.max_error = 0.5;
  const auto a = ransac(LineEstimator{p}, o), b = ransac(LineEstimator{p}, o);
  REQUIRE(a.success);
  CHECK(a.model[0] == Approx(2).margin(0.02));
  CHECK(a.model[1] == Approx(1).margin(0.1));
  size_t wrong = 0;
  for (size_t i = 0; i < p.size(); ++i) wrong += bool(a.inlier_mask[i]) == bool(outlier[i]);
  CHECK(wrong <= 3);  // outliers that happen to fall on the line
  CHECK(a.inlier_mask == b.inlier_mask);
  CHECK(a.model == b.model);
  CHECK(a.iterations == b.iterations);
  // 70 % inliers, samples of 2: a few iterations suffice, so min_iterations rules.
  CHECK(a.iterations == o.min_iterations);
  o.seed = 99;
  const auto c = ransac(LineEstimator{p}, o);
  CHECK(c.model[0] == Approx(2).margin(0.02));

  const std::vector<Vec2> one = {Vec2(1, 1)};
  CHECK_FALSE(ransac(LineEstimator{one}, o).success);

  RansacOptions bad;
  bad.confidence = 1;
  CHECK_THROWS_AS(ransac(LineEstimator{p}, bad), px::Error);
  CHECK_THROWS_WITH(bad.check(), Catch::Contains("confidence"));
  bad = {};
  bad.max_iterations = 10;
  CHECK_THROWS_WITH(bad.check(), Catch::Contains("max_iterations"));
  bad = {};
  bad.max_error = -1;
  CHECK_THROWS_WITH(bad.check(), Catch::Contains("max_error"));
}

namespace {
struct Pair {
  std::vector<Vec2> p1, p2;
  std::vector<char> outlier;
};
Pair make_views(const Pose& pose2, bool planar, double noise, double outliers, uint32_t seed, int n = 200) {
  std::mt19937 rng(seed);
  const Camera cam = test_camera();
  const auto pts = random_points(rng, n, planar);
  Pair p;
  p.p1 = observe(cam, Pose(), pts, rng, noise);
  p.p2 = observe(cam, pose2, pts, rng, noise);
  p.outlier = corrupt(p.p2, outliers, rng);
  return p;
}
}  // namespace

TEST_CASE("sfm two-view geometry: calibrated scene, exact and with noise and outliers") {
  const Camera cam = test_camera();
  SECTION("exact") {
    const Pair p = make_views(kPose2, false, 0, 0, 11);
    const auto g = estimate_two_view(cam, p.p1, cam, p.p2, identity_matches(p.p1.size()));
    CHECK(g.config == TwoViewConfig::calibrated);
    REQUIRE(g.has_pose);
    CHECK(g.inlier_matches.size() == p.p1.size());
    CHECK(rotation_error_deg(g.cam2_from_cam1.R(), kPose2.R()) < 0.1);
    CHECK(angle_deg(g.cam2_from_cam1.t, kPose2.t) < 0.1);
    CHECK(g.cam2_from_cam1.t.norm() == Approx(1));
  }
  SECTION("1 px noise, 30 % outliers") {
    const Pair p = make_views(kPose2, false, 1, 0.3, 12);
    const auto matches = identity_matches(p.p1.size());
    const auto g = estimate_two_view(cam, p.p1, cam, p.p2, matches);
    CHECK(g.config == TwoViewConfig::calibrated);
    REQUIRE(g.has_pose);
    CHECK(rotation_error_deg(g.cam2_from_cam1.R(), kPose2.R()) < 0.5);
    CHECK(angle_deg(g.cam2_from_cam1.t, kPose2.t) < 3);
    size_t true_inliers = 0, kept_outliers = 0;
    for (char o : p.outlier) true_inliers += !o;
    for (const Match& m : g.inlier_matches) kept_outliers += p.outlier[m.i1];
    CHECK(g.inlier_matches.size() >= size_t(0.95 * true_inliers));
    CHECK(kept_outliers <= 3);
    // Baseline ~1 at depths 4-8: angles of 7-14 degrees.
    CHECK(g.tri_angle > 6 * kDeg);
    CHECK(g.tri_angle < 15 * kDeg);
    // Same seed, same answer.
    const auto again = estimate_two_view(cam, p.p1, cam, p.p2, matches);
    REQUIRE(again.inlier_matches.size() == g.inlier_matches.size());
    for (size_t i = 0; i < g.inlier_matches.size(); ++i)
      CHECK(again.inlier_matches[i].i1 == g.inlier_matches[i].i1);
    CHECK(again.E == g.E);
  }
  SECTION("no prior focal lengths: uncalibrated") {
    const Pair p = make_views(kPose2, false, 1, 0.3, 13);
    const Camera guess = test_camera(false);
    const auto g = estimate_two_view(guess, p.p1, guess, p.p2, identity_matches(p.p1.size()));
    CHECK(g.config == TwoViewConfig::uncalibrated);
    CHECK(g.num_E_inliers == 0);
    REQUIRE(g.has_pose);
    CHECK(rotation_error_deg(g.cam2_from_cam1.R(), kPose2.R()) < 1);
  }
}

TEST_CASE("sfm two-view geometry: planar, panoramic, watermark and degenerate pairs") {
  const Camera cam = test_camera();
  SECTION("a plane seen with translation") {
    const Pair p = make_views(kPose2, true, 1, 0.3, 14);
    const auto g = estimate_two_view(cam, p.p1, cam, p.p2, identity_matches(p.p1.size()));
    CHECK(g.config == TwoViewConfig::planar);
    REQUIRE(g.has_pose);
    CHECK(g.cam2_from_cam1.t.norm() == Approx(1));
    CHECK(g.tri_angle > 1 * kDeg);
  }
  SECTION("pure rotation") {
    const Pose rot = make_pose(Vec3(0.1, 1, 0.2), 10, Vec3::Zero());
    const Pair p = make_views(rot, false, 1, 0.3, 15);
    const auto g = estimate_two_view(cam, p.p1, cam, p.p2, identity_matches(p.p1.size()));
    CHECK(g.config == TwoViewConfig::panoramic);
    REQUIRE(g.has_pose);
    CHECK(g.cam2_from_cam1.t.norm() == 0);
    CHECK(g.tri_angle == 0);
    CHECK(rotation_error_deg(g.cam2_from_cam1.R(), rot.R()) < 0.5);
  }
  SECTION("a translated overlay in the border") {
    std::mt19937 rng(16);
    std::uniform_real_distribution<double> ux(0, 640), uy(0, 40);
    std::vector<Vec2> p1, p2;
    for (int i = 0; i < 60; ++i) {
      p1.emplace_back(ux(rng), i % 2 ? uy(rng) : 480 - uy(rng));
      p2.push_back(p1.back() + Vec2(3, -2));
    }
    const auto g = estimate_two_view(cam, p1, cam, p2, identity_matches(p1.size()));
    CHECK(g.config == TwoViewConfig::watermark);
    CHECK_FALSE(g.has_pose);
    TwoViewOptions o;
    o.detect_watermark = false;
    CHECK(estimate_two_view(cam, p1, cam, p2, identity_matches(p1.size()), o).config !=
          TwoViewConfig::watermark);
  }
  SECTION("too few matches, identical points, bad input") {
    const Pair p = make_views(kPose2, false, 0, 0, 17);
    const auto g = estimate_two_view(cam, p.p1, cam, p.p2, identity_matches(10));
    CHECK(g.config == TwoViewConfig::degenerate);
    CHECK(g.inlier_matches.empty());
    CHECK_FALSE(g.has_pose);
    const std::vector<Vec2> same(40, Vec2(100, 100));
    CHECK(estimate_two_view(cam, same, cam, same, identity_matches(40)).config == TwoViewConfig::degenerate);
    std::vector<Match> bad = identity_matches(20);
    bad[5].i2 = 1000;
    CHECK_THROWS_WITH(estimate_two_view(cam, p.p1, cam, p.p2, bad), Catch::Contains("match 5"));
    TwoViewOptions o;
    o.max_H_inlier_ratio = 2;
    CHECK_THROWS_WITH(estimate_two_view(cam, p.p1, cam, p.p2, bad, o), Catch::Contains("max_H_inlier_ratio"));
    o = {};
    o.ransac.min_inlier_ratio = 0;
    CHECK_THROWS_AS(estimate_two_view(cam, p.p1, cam, p.p2, bad, o), px::Error);
  }
}

TEST_CASE("sfm absolute pose: P3P LO-RANSAC under outliers, exact data, failures") {
  std::mt19937 rng(18);
  const Camera cam = test_camera();
  const Pose truth = make_pose(Vec3(0.3, -1, 0.2), 12, Vec3(0.5, -0.3, 0.2));
  const auto world = random_points(rng, 150);
  SECTION("exact") {
    const auto px = observe(cam, truth, world, rng, 0);
    const auto r = estimate_absolute_pose(cam, px, world);
    REQUIRE(r.success);
    CHECK(r.num_inliers == world.size());
    CHECK(rotation_error_deg(r.pose.R(), truth.R()) < 1e-6);
    CHECK((r.pose.center() - truth.center()).norm() < 1e-6);
  }
  SECTION("1 px noise, 30 % outliers, deterministic") {
    auto px = observe(cam, truth, world, rng, 1);
    const auto outlier = corrupt(px, 0.3, rng);
    const auto r = estimate_absolute_pose(cam, px, world);
    REQUIRE(r.success);
    CHECK(rotation_error_deg(r.pose.R(), truth.R()) < 0.3);
    CHECK((r.pose.center() - truth.center()).norm() < 0.05);
    size_t missed = 0, kept = 0;
    for (size_t i = 0; i < px.size(); ++i) {
      missed += !outlier[i] && !r.inlier_mask[i];
      kept += outlier[i] && r.inlier_mask[i];
    }
    CHECK(missed == 0);  // 1 px noise against a 12 px threshold
    CHECK(kept <= 3);
    const auto again = estimate_absolute_pose(cam, px, world);
    CHECK(again.inlier_mask == r.inlier_mask);
    CHECK(again.pose.t == r.pose.t);
  }
  SECTION("degenerate and bad input") {
    const auto px = observe(cam, truth, world, rng, 0);
    const std::vector<Vec2> two(px.begin(), px.begin() + 2);
    const std::vector<Vec3> two_w(world.begin(), world.begin() + 2);
    CHECK_FALSE(estimate_absolute_pose(cam, two, two_w).success);
    std::vector<Vec3> line;
    for (int i = 0; i < 40; ++i) line.emplace_back(0.1 * i, 0, 5);
    CHECK_FALSE(estimate_absolute_pose(cam, observe(cam, truth, line, rng, 0), line).success);
    CHECK_THROWS_AS(estimate_absolute_pose(cam, px, two_w), px::Error);
    AbsolutePoseOptions o;
    o.ransac.max_error = 0;
    CHECK_THROWS_WITH(estimate_absolute_pose(cam, px, world, o), Catch::Contains("max_error"));
  }
}
