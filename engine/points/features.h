#pragma once
// FPFH descriptors, RANSAC global registration on feature matches, ISS keypoints.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <vector>

#include "io/point_cloud.h"
#include "points/kdtree.h"
#include "points/registration.h"

namespace px::points {

using Fpfh = std::array<float, 33>;

// Fast Point Feature Histograms (Rusu 2009) with Open3D's conventions:
// 11 bins each for the angle (atan2), alpha and phi pair features; SPFH
// weight 100 / neighbours; FPFH = SPFH(p) + sum_k SPFH(k) / d_k^2,
// each 11-bin block of the neighbour sum normalised to 100. Needs normals.
std::vector<Fpfh> compute_fpfh(const io::PointCloud& pc, const Neighbourhood& nb);

struct RansacOptions {
  double max_dist = 0.75;  // inlier distance for scoring hypotheses
  int ransac_n = 3;
  bool mutual_filter = true;     // keep feature matches that are mutual nearest
  double edge_length = 0.9;      // similarity of sampled edge lengths (0 = off)
  double distance_check = 0.75;  // sampled pairs must align within this (0 = off)
  int max_iterations = 100000;
  double confidence = 0.999;  // early stop: iterations >= log(1-c)/log(1-fitness^n)
  uint64_t seed = 1;
  bool refit = true;  // least-squares re-fit on the winner's inlier matches
  void check() const;
};

// Open3D's RANSAC: sample ransac_n matches, reject by edge length, fit by
// Kabsch, reject by distance, score on the whole source (fitness, then RMSE).
// Batches of hypotheses run on threads with per-iteration seeds, so the
// result is identical for any thread count.
RegistrationResult ransac_registration(const io::PointCloud& src, const io::PointCloud& tgt,
                                       const std::vector<Fpfh>& fs, const std::vector<Fpfh>& ft,
                                       const RansacOptions& o);

// ISS keypoints (Zhong 2009, as Open3D): points whose scatter matrix over
// radius r has eigenvalues l1 >= l2 >= l3 with l2/l1 < gamma21 and
// l3/l2 < gamma32, at least min_neighbours neighbours, and the largest l3
// within non-max radius nms_r. Returns indices, ascending. Open3D's
// defaults for r and nms_r (when given as 0) are 6 * model_resolution(pc).
std::vector<size_t> iss_keypoints(const io::PointCloud& pc, double r, double nms_r, double gamma21 = 0.975,
                                  double gamma32 = 0.975, int min_neighbours = 5);

// Mean distance from each point to its nearest other point (Open3D's
// ComputeModelResolution); 0 for fewer than 2 points.
double model_resolution(const io::PointCloud& pc);

}  // namespace px::points
