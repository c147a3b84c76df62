#include "sfm/absolute_pose.h"

#include <limits>
#include <string>

#include "sfm/solvers.h"

namespace px::sfm {

namespace {

struct P3PEstimator {
  using Model = Pose;
  static constexpr size_t kMinSample = 3;
  std::span<const Vec2> xn;
  std::span<const Vec3> world;
  size_t size() const { return xn.size(); }
  void minimal(std::span<const size_t> s, std::vector<Model>& out) const {
    std::vector<Vec3> bearings;
    for (size_t i : s) bearings.push_back(xn[i].homogeneous());
    out = p3p(bearings, select(world, s));
  }
  // Local optimisation: EPnP on all the inliers (a fresh estimate, not tied to
  // the sample, as COLMAP's LO step), then LM; LM alone where EPnP cannot (planar points).
  bool refine(const std::vector<size_t>& inliers, Model& pose) const {
    const std::vector<Vec2> x = select(xn, inliers);
    const std::vector<Vec3> X = select(world, inliers);
    pose = refine_absolute_pose(epnp(x, X).value_or(pose), x, X);
    return true;
  }
  double residual2(size_t i, const Model& pose) const {
    const Vec3 X = pose.apply(world[i]);
    if (!(X.z() > 1e-12)) return std::numeric_limits<double>::infinity();
    return (X.hnormalized() - xn[i]).squaredNorm();
  }
};

}  // namespace

void AbsolutePoseOptions::check() const {
  ransac.check();
  check_option(min_num_inliers >= 3, "min_num_inliers", "must be >= 3");
}

AbsolutePose estimate_absolute_pose(const Camera& camera, const std::vector<Vec2>& pixels,
                                    const std::vector<Vec3>& world, const AbsolutePoseOptions& o) {
  o.check();
  if (pixels.size() != world.size())
    fail("estimate_absolute_pose",
         std::to_string(pixels.size()) + " pixels but " + std::to_string(world.size()) + " world points");
  std::vector<Vec2> xn;
  for (const Vec2& p : pixels) xn.push_back(camera.unproject(p));
  RansacOptions ro = o.ransac;
  ro.max_error = o.ransac.max_error / ((camera.fx() + camera.fy()) / 2);
  const P3PEstimator est{xn, world};
  const auto rep = ransac(est, ro);
  AbsolutePose out;
  if (!rep.success) return out;
  out.pose = rep.model;
  if (o.refine) {
    std::vector<size_t> inliers;
    for (size_t i = 0; i < xn.size(); ++i)
      if (rep.inlier_mask[i]) inliers.push_back(i);
    est.refine(inliers, out.pose);
  }
  const double thr2 = ro.max_error * ro.max_error;
  out.inlier_mask.assign(xn.size(), 0);
  for (size_t i = 0; i < xn.size(); ++i)
    if (est.residual2(i, out.pose) <= thr2) out.inlier_mask[i] = 1, ++out.num_inliers;
  out.success = out.num_inliers >= size_t(o.min_num_inliers);
  return out;
}

}  // namespace px::sfm
