#pragma once
// Cropping, sampling and outlier removal. Every function keeps every
// attribute of the kept points and can report the kept indices.
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "io/point_cloud.h"

namespace px::points {

using io::PointCloud;

// Voxel grid with Open3D's convention: the grid origin is
// min_bound - size/2, so voxel (i,j,k) spans origin + [i,i+1)*size.
// Each occupied voxel yields the mean of every attribute of its points
// (normals are re-normalised). Output order is ascending voxel (z, y, x)
// key, so the result is deterministic. Non-finite points are ignored.
PointCloud voxel_downsample(const PointCloud& pc, double voxel);

PointCloud crop_aabb(const PointCloud& pc, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi,
                     std::vector<size_t>* kept = nullptr);
// Oriented box: centre, rotation whose columns are the box axes, and
// half-extents along those axes.
struct Obb {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d half = Eigen::Vector3d::Ones();
};
PointCloud crop_obb(const PointCloud& pc, const Obb& box, std::vector<size_t>* kept = nullptr);
// Keeps points whose attribute (see io::attribute) lies in [lo, hi]
// (outside it with `negative`).
PointCloud pass_through(const PointCloud& pc, const std::string& field, double lo, double hi,
                        bool negative = false, std::vector<size_t>* kept = nullptr);

// Keeps round(ratio * n) points drawn without replacement, in input order.
PointCloud random_downsample(const PointCloud& pc, double ratio, uint64_t seed = 0);
// Every k-th point starting at 0 (Open3D uniform_down_sample).
PointCloud uniform_downsample(const PointCloud& pc, size_t every_k);
// Farthest-point sampling from point 0 (Open3D's start), m points.
PointCloud farthest_point_sample(const PointCloud& pc, size_t m, std::vector<size_t>* kept = nullptr);

// Open3D's statistical outlier removal: for each point the mean distance to
// its k nearest (the point itself included), then keep points whose mean is
// > 0 and < mean + std_ratio * std (std Bessel-corrected over all points).
PointCloud statistical_outlier_removal(const PointCloud& pc, int k, double std_ratio,
                                       std::vector<size_t>* kept = nullptr);
// Keeps points whose r-ball (the point included) holds at least min_points.
PointCloud radius_outlier_removal(const PointCloud& pc, double r, int min_points,
                                  std::vector<size_t>* kept = nullptr);

// p' = R p + t for the 4x4 T = [R t; 0 1] (rows 4 must be 0 0 0 1): normals
// turn by the inverse transpose of R (renormalised), every other attribute,
// the grid and the faces are kept. Throws px::Error naming `where` for a
// singular or projective T.
PointCloud transformed(const PointCloud& pc, const Eigen::Matrix4d& T, const std::string& where = "--matrix");

// The clouds one after another (faces re-indexed, unorganised). Colours,
// normals, intensity and scalar fields are kept when every input has them;
// the names of those dropped go to `dropped` ("normals", "field gps_time").
// LAS records are kept when every input carries the same ones.
PointCloud merge(const std::vector<PointCloud>& clouds, std::vector<std::string>* dropped = nullptr);

}  // namespace px::points
