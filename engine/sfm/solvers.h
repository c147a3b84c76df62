#pragma once
// Minimal and linear solvers of two-view and absolute geometry, and their
// least-squares refinements (Eigen only).
// Conventions: x1, x2 are normalised image coordinates (Camera::unproject)
// unless a name says pixels; epipolar matrices satisfy x2^T E x1 = 0 and
// homographies x2 ~ H x1. A relative pose is cam2_from_cam1 (camera 1 at the
// origin, x_cam2 = R x_cam1 + t). Solvers return nothing (empty or nullopt) on
// degenerate input (collinear points, coincident points, too few points); they
// never throw.
#include <Eigen/Core>
#include <optional>
#include <span>
#include <vector>

#include "sfm/types.h"

namespace px::sfm {

using Mat34 = Eigen::Matrix<double, 3, 4>;

// [R | t] of a world-to-camera pose.
Mat34 pose_matrix(const Pose& p);
// E = [t]x R.
Mat3 essential_from_pose(const Pose& cam2_from_cam1);

// Five-point essential matrix (Stewenius, Engels & Nister 2006): null space of
// the 5x9 epipolar system, the ten cubic constraints, Gauss-Jordan elimination
// and the eigenvectors of the 10x10 action matrix. Up to 10 real solutions,
// |E| = 1. More than 5 points: the least-squares null space.
std::vector<Mat3> essential_5pt(std::span<const Vec2> x1, std::span<const Vec2> x2);

// Seven-point fundamental matrix on Hartley-normalised points: up to 3 roots of
// det(a F1 + (1 - a) F2) = 0. Any image coordinates (pixels here), |F| = 1.
std::vector<Mat3> fundamental_7pt(std::span<const Vec2> p1, std::span<const Vec2> p2);
// Normalised eight-point fundamental matrix (>= 8 points), rank 2 enforced.
std::optional<Mat3> fundamental_8pt(std::span<const Vec2> p1, std::span<const Vec2> p2);

// Normalised DLT homography from >= 4 points, |H| = 1.
std::optional<Mat3> homography_dlt(std::span<const Vec2> p1, std::span<const Vec2> p2);

// Squared Sampson distance of a correspondence to an epipolar matrix (E or F).
double sampson_error2(const Mat3& F, const Vec2& x1, const Vec2& x2);
// Squared transfer error |x2 - H x1| in image 2 (infinite when H x1 is at infinity).
double homography_error2(const Mat3& H, const Vec2& x1, const Vec2& x2);

// The four (R, t) of an essential matrix, |t| = 1.
std::vector<Pose> decompose_essential(const Mat3& E);
// The decomposition of a normalised homography Hn ~ R + t n^T / d (plane n^T x = d
// in camera 1): one pure rotation (t = 0) when Hn is a rotation up to scale,
// else four (R, t / d) (Ma, Soatto, Kosecka & Sastry 2004, 5.3.3).
std::vector<Pose> decompose_homography(const Mat3& Hn);

// The rotation R minimising sum |b2 - R b1|^2 over the unit bearings of x1 <-> x2
// (Kabsch): the two-view model of a camera turning about its centre.
Mat3 rotation_between(std::span<const Vec2> x1, std::span<const Vec2> x2);

// Of `candidates`, the pose with the most correspondences triangulating in front
// of both cameras (depth in (0, 1000 |t|)); nullopt when none does. A pure
// rotation (t = 0) is returned as is, with no points. `points` receives the
// chosen pose's points in camera-1 coordinates.
std::optional<Pose> choose_by_cheirality(const std::vector<Pose>& candidates, std::span<const Vec2> x1,
                                         std::span<const Vec2> x2, std::vector<Vec3>* points = nullptr);

// Linear (DLT) triangulation from >= 2 views of world-to-camera [R | t];
// nullopt when the point is at infinity or the system is degenerate.
std::optional<Vec3> triangulate(std::span<const Mat34> poses, std::span<const Vec2> x);
// Angle (radians) at X between the rays to the camera centres c1 and c2.
double triangulation_angle(const Vec3& c1, const Vec3& c2, const Vec3& X);
// X lies in front of every camera and some pair of views sees it under at least min_angle radians.
bool check_triangulation(const Vec3& X, std::span<const Mat34> poses, double min_angle);

// Lambda Twist P3P (Persson & Nordberg 2018): world-to-camera poses mapping the
// three world points onto the three bearing vectors (any length, normalised
// here). Up to 4 solutions; none for collinear points.
std::vector<Pose> p3p(std::span<const Vec3> bearings, std::span<const Vec3> world);

// EPnP (Lepetit, Moreno-Noguer & Fua 2009): the world-to-camera pose from
// n >= 4 points in normalised coordinates, linear in n. Four control points
// (centroid and principal axes), the best of the paper's three null-space
// approximations after Gauss-Newton on the betas. nullopt for coplanar or
// collinear points.
std::optional<Pose> epnp(std::span<const Vec2> xn, std::span<const Vec3> world);

// Levenberg-Marquardt on the squared reprojection error in normalised
// coordinates, rotation updated by angle-axis. Needs >= 3 points.
Pose refine_absolute_pose(const Pose& init, std::span<const Vec2> xn, std::span<const Vec3> world,
                          int max_iterations = 30);
// Levenberg-Marquardt on the Sampson error of E = [t]x R over R (angle-axis) and
// the direction of t (|t| = 1 kept). Needs >= 5 correspondences.
Pose refine_relative_pose(const Pose& init, std::span<const Vec2> x1, std::span<const Vec2> x2,
                          int max_iterations = 30);

}  // namespace px::sfm
