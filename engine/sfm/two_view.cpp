#include "sfm/two_view.h"

#include <Eigen/LU>
#include <algorithm>
#include <optional>
#include <string>

#include "sfm/solvers.h"

namespace px::sfm {

namespace {

// x2^T E x1 = 0 on normalised points; LO re-fits the pose by Sampson LM.
struct EssentialEstimator {
  using Model = Mat3;
  static constexpr size_t kMinSample = 5;
  std::span<const Vec2> x1, x2;
  size_t size() const { return x1.size(); }
  void minimal(std::span<const size_t> s, std::vector<Model>& out) const {
    out = essential_5pt(select(x1, s), select(x2, s));
  }
  bool refine(const std::vector<size_t>& inliers, Model& E) const {
    const auto a = select(x1, inliers), b = select(x2, inliers);
    const auto pose = choose_by_cheirality(decompose_essential(E), a, b);
    if (!pose) return false;
    E = essential_from_pose(refine_relative_pose(*pose, a, b));
    return true;
  }
  double residual2(size_t i, const Model& E) const { return sampson_error2(E, x1[i], x2[i]); }
};

// Pixels; seven-point samples, eight-point LO.
struct FundamentalEstimator {
  using Model = Mat3;
  static constexpr size_t kMinSample = 7;
  std::span<const Vec2> p1, p2;
  size_t size() const { return p1.size(); }
  void minimal(std::span<const size_t> s, std::vector<Model>& out) const {
    out = fundamental_7pt(select(p1, s), select(p2, s));
  }
  bool refine(const std::vector<size_t>& inliers, Model& F) const {
    const auto f = fundamental_8pt(select(p1, inliers), select(p2, inliers));
    if (f) F = *f;
    return f.has_value();
  }
  double residual2(size_t i, const Model& F) const { return sampson_error2(F, p1[i], p2[i]); }
};

struct HomographyEstimator {
  using Model = Mat3;
  static constexpr size_t kMinSample = 4;
  std::span<const Vec2> p1, p2;
  size_t size() const { return p1.size(); }
  void minimal(std::span<const size_t> s, std::vector<Model>& out) const {
    out.clear();
    if (const auto h = homography_dlt(select(p1, s), select(p2, s))) out.push_back(*h);
  }
  bool refine(const std::vector<size_t>& inliers, Model& H) const {
    const auto h = homography_dlt(select(p1, inliers), select(p2, inliers));
    if (h) H = *h;
    return h.has_value();
  }
  double residual2(size_t i, const Model& H) const { return homography_error2(H, p1[i], p2[i]); }
};

// p2 = p1 + t: the motion of a watermark or time stamp burnt into the frames.
struct TranslationEstimator {
  using Model = Vec2;
  static constexpr size_t kMinSample = 1;
  std::span<const Vec2> p1, p2;
  size_t size() const { return p1.size(); }
  void minimal(std::span<const size_t> s, std::vector<Model>& out) const { out = {p2[s[0]] - p1[s[0]]}; }
  bool refine(const std::vector<size_t>& inliers, Model& t) const {
    t.setZero();
    for (size_t i : inliers) t += p2[i] - p1[i];
    t /= double(inliers.size());
    return true;
  }
  double residual2(size_t i, const Model& t) const { return (p1[i] + t - p2[i]).squaredNorm(); }
};

Mat3 calibration(const Camera& c) {
  Mat3 K;
  K << c.fx(), 0, c.cx(), 0, c.fy(), c.cy(), 0, 0, 1;
  return K;
}

double mean_focal(const Camera& c) { return (c.fx() + c.fy()) / 2; }

double ratio(size_t a, size_t b) { return b ? double(a) / double(b) : (a ? INFINITY : 0); }

// COLMAP's watermark test: most inliers lie in the border of both images and
// follow one image translation.
bool is_watermark(const Camera& c1, std::span<const Vec2> p1, const Camera& c2, std::span<const Vec2> p2,
                  const TwoViewOptions& o) {
  auto in_border = [&](const Camera& c, const Vec2& p) {
    const double b = o.watermark_border_size * std::hypot(c.width, c.height);
    return p.x() < b || p.y() < b || p.x() > c.width - b || p.y() > c.height - b;
  };
  size_t border = 0;
  for (size_t i = 0; i < p1.size(); ++i) border += in_border(c1, p1[i]) && in_border(c2, p2[i]);
  if (ratio(border, p1.size()) < o.watermark_min_inlier_ratio) return false;
  RansacOptions ro = o.ransac;
  ro.max_error = o.watermark_max_error;
  ro.min_inlier_ratio = o.watermark_min_inlier_ratio;
  const auto rep = ransac(TranslationEstimator{p1, p2}, ro);
  return ratio(rep.num_inliers, p1.size()) >= o.watermark_min_inlier_ratio;
}

double median(std::vector<double> v) {
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  return v[m];
}

// The rotation fitted to H's inliers when it maps min_R_H_inlier_ratio of them
// onto their image-2 pixels within max_error.
std::optional<Mat3> pure_rotation(const Camera& c2, const std::vector<Vec2>& x1, const std::vector<Vec2>& x2,
                                  const std::vector<Vec2>& p2, const std::vector<char>& H_inliers,
                                  const TwoViewOptions& o) {
  std::vector<size_t> idx;
  for (size_t i = 0; i < H_inliers.size(); ++i)
    if (H_inliers[i]) idx.push_back(i);
  const Mat3 R = rotation_between(select(std::span(x1), idx), select(std::span(x2), idx));
  size_t inliers = 0;
  for (size_t i : idx) {
    const Vec3 b = R * x1[i].homogeneous();
    inliers += b.z() > 0 && (c2.project(b.hnormalized()) - p2[i]).norm() <= o.ransac.max_error;
  }
  if (ratio(inliers, idx.size()) < o.min_R_H_inlier_ratio) return std::nullopt;
  return R;
}

// The relative pose of the configuration's model by cheirality; a planar or
// panoramic configuration is resolved by whether H decomposes with translation.
void estimate_pose(const Camera& c1, const Camera& c2, std::span<const Vec2> x1, std::span<const Vec2> x2,
                   TwoViewGeometry& g) {
  std::vector<Pose> candidates;
  const Mat3 K1 = calibration(c1), K2 = calibration(c2);
  switch (g.config) {
    case TwoViewConfig::calibrated:
      candidates = decompose_essential(g.E);
      break;
    case TwoViewConfig::uncalibrated:
      candidates = decompose_essential(K2.transpose() * g.F * K1);
      break;
    case TwoViewConfig::planar_or_panoramic:
      candidates = decompose_homography(K2.inverse() * g.H * K1);
      break;
    default:
      return;
  }
  std::vector<Vec3> points;
  const auto pose = choose_by_cheirality(candidates, x1, x2, &points);
  if (!pose) return;
  g.has_pose = true;
  g.cam2_from_cam1 = *pose;
  if (g.config == TwoViewConfig::planar_or_panoramic)
    g.config = pose->t.squaredNorm() == 0 ? TwoViewConfig::panoramic : TwoViewConfig::planar;
  if (!points.empty()) {
    std::vector<double> angles;
    for (const Vec3& X : points) angles.push_back(triangulation_angle(Vec3::Zero(), pose->center(), X));
    g.tri_angle = median(std::move(angles));
    g.cam2_from_cam1.t.normalize();
  }
}

}  // namespace

TwoViewGeometry TwoViewGeometry::inverted() const {
  TwoViewGeometry g = *this;
  for (Match& m : g.inlier_matches) std::swap(m.i1, m.i2);
  g.F.transposeInPlace();
  g.E.transposeInPlace();
  if (H.determinant() != 0) g.H = H.inverse();
  g.cam2_from_cam1.q = cam2_from_cam1.q.conjugate();
  g.cam2_from_cam1.t = -(g.cam2_from_cam1.q * cam2_from_cam1.t);
  return g;
}

const char* config_name(TwoViewConfig c) {
  switch (c) {
    case TwoViewConfig::undefined:
      return "undefined";
    case TwoViewConfig::multiple:
      return "multiple";
    case TwoViewConfig::degenerate:
      return "degenerate";
    case TwoViewConfig::calibrated:
      return "calibrated";
    case TwoViewConfig::uncalibrated:
      return "uncalibrated";
    case TwoViewConfig::planar:
      return "planar";
    case TwoViewConfig::panoramic:
      return "panoramic";
    case TwoViewConfig::planar_or_panoramic:
      return "planar_or_panoramic";
    case TwoViewConfig::watermark:
      return "watermark";
  }
  return "?";
}

void TwoViewOptions::check() const {
  ransac.check();
  check_option(min_num_inliers >= 0, "min_num_inliers", "must be >= 0");
  check_option(min_E_F_inlier_ratio >= 0 && min_E_F_inlier_ratio <= 1, "min_E_F_inlier_ratio",
               "must be in [0, 1]");
  check_option(max_H_inlier_ratio >= 0 && max_H_inlier_ratio <= 1, "max_H_inlier_ratio", "must be in [0, 1]");
  check_option(min_R_H_inlier_ratio >= 0 && min_R_H_inlier_ratio <= 1, "min_R_H_inlier_ratio",
               "must be in [0, 1]");
  check_option(watermark_min_inlier_ratio >= 0 && watermark_min_inlier_ratio <= 1,
               "watermark_min_inlier_ratio", "must be in [0, 1]");
  check_option(watermark_border_size >= 0 && watermark_border_size <= 1, "watermark_border_size",
               "must be in [0, 1]");
  check_option(watermark_max_error > 0, "watermark_max_error", "must be positive");
}

TwoViewGeometry estimate_two_view(const Camera& c1, const std::vector<Vec2>& px1, const Camera& c2,
                                  const std::vector<Vec2>& px2, const std::vector<Match>& matches,
                                  const TwoViewOptions& o) {
  o.check();
  for (size_t i = 0; i < matches.size(); ++i)
    if (matches[i].i1 >= px1.size() || matches[i].i2 >= px2.size())
      fail("estimate_two_view", "match " + std::to_string(i) + ": keypoint index out of range");
  TwoViewGeometry g;
  const size_t min_inliers = size_t(o.min_num_inliers);
  if (matches.size() < min_inliers) return g;

  std::vector<Vec2> p1, p2, x1, x2;
  for (const Match& m : matches) {
    p1.push_back(px1[m.i1]);
    p2.push_back(px2[m.i2]);
    x1.push_back(c1.unproject(p1.back()));
    x2.push_back(c2.unproject(p2.back()));
  }
  RansacReport<Mat3> E, F, H;
  if (c1.prior_focal && c2.prior_focal) {
    RansacOptions eo = o.ransac;
    eo.max_error = (o.ransac.max_error / mean_focal(c1) + o.ransac.max_error / mean_focal(c2)) / 2;
    E = ransac(EssentialEstimator{x1, x2}, eo);
  }
  F = ransac(FundamentalEstimator{p1, p2}, o.ransac);
  H = ransac(HomographyEstimator{p1, p2}, o.ransac);
  g.E = E.model, g.F = F.model, g.H = H.model;
  g.num_E_inliers = E.num_inliers, g.num_F_inliers = F.num_inliers, g.num_H_inliers = H.num_inliers;

  const bool e_ok = E.success && E.num_inliers >= min_inliers;
  const bool f_ok = F.success && F.num_inliers >= min_inliers;
  const bool h_ok = H.success && H.num_inliers >= min_inliers;
  const RansacReport<Mat3>* best = nullptr;
  // H explaining nearly as much as the epipolar model means a plane or no baseline.
  auto planar_check = [&](const RansacReport<Mat3>& epipolar, TwoViewConfig otherwise) {
    if (ratio(H.num_inliers, epipolar.num_inliers) > o.max_H_inlier_ratio) {
      g.config = TwoViewConfig::planar_or_panoramic;
      if (H.num_inliers > best->num_inliers) best = &H;
    } else {
      g.config = otherwise;
    }
  };
  if (e_ok && ratio(E.num_inliers, F.num_inliers) > o.min_E_F_inlier_ratio) {
    best = E.num_inliers >= F.num_inliers ? &E : &F;
    planar_check(E, TwoViewConfig::calibrated);
  } else if (f_ok) {
    best = &F;
    planar_check(F, TwoViewConfig::uncalibrated);
  } else if (h_ok) {
    best = &H;
    g.config = TwoViewConfig::planar_or_panoramic;
  } else {
    return g;
  }

  std::vector<Vec2> in_p1, in_p2, in_x1, in_x2;
  for (size_t i = 0; i < matches.size(); ++i) {
    if (!best->inlier_mask[i]) continue;
    g.inlier_matches.push_back(matches[i]);
    in_p1.push_back(p1[i]), in_p2.push_back(p2[i]);
    in_x1.push_back(x1[i]), in_x2.push_back(x2[i]);
  }
  if (o.detect_watermark && is_watermark(c1, in_p1, c2, in_p2, o)) {
    g.config = TwoViewConfig::watermark;
    return g;
  }
  estimate_pose(c1, c2, in_x1, in_x2, g);
  if (g.config == TwoViewConfig::planar || g.config == TwoViewConfig::planar_or_panoramic) {
    if (const auto R = pure_rotation(c2, x1, x2, p2, H.inlier_mask, o)) {
      g.config = TwoViewConfig::panoramic;
      g.has_pose = true;
      g.cam2_from_cam1 = Pose{Eigen::Quaterniond(*R), Vec3::Zero()};
      g.tri_angle = 0;
    }
  }
  return g;
}

}  // namespace px::sfm
