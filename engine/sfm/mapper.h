#pragma once
// Incremental mapping (COLMAP's IncrementalMapper, on precomputed tracks):
// an initial pair with many inliers and a wide baseline, then one image at a
// time registered by absolute pose on its 2D-3D correspondences, new tracks
// triangulated, local bundle adjustment around each new image and global
// adjustment as the model grows, with outlier filtering after each.
#include <cstdint>
#include <functional>
#include <vector>

#include "sfm/bundle.h"
#include "sfm/tracks.h"
#include "sfm/types.h"

namespace px::sfm {

struct MapperOptions {
  int init_min_inliers = 100;
  double init_min_tri_angle = 16;  // degrees, relaxed by halves down to 4 when no pair qualifies
  double abs_pose_max_error = 12;  // pixels (RANSAC threshold)
  int abs_pose_min_inliers = 30;
  double abs_pose_min_inlier_ratio = 0.25;
  double max_reproj_error = 4;   // pixels: triangulation, continuation and filtering
  double min_tri_angle = 1.5;    // degrees: a point must be seen from at least this angle
  int local_ba_images = 6;       // the new image and its best-connected registered neighbours
  double global_ba_ratio = 1.1;  // global adjustment when the registered count grows by this factor
  int global_ba_every = 10;      // ... or by this many images
  int local_ba_iterations = 25;  // at most, as COLMAP (the last global adjustment converges anyway)
  int global_ba_iterations = 50;
  int min_model_images = 3;  // map_models: smaller models are dropped
  int max_models = 50;       // map_models: at most this many
  BundleOptions ba;
  // COLMAP's ba_refine_principal_point, in the final global adjustment only:
  // cameras with at least principal_point_min_images registered images free
  // cx, cy. A principal point that leaves the central region (within
  // principal_point_max_offset of the size from the image centre) reverts
  // the whole adjustment, with a warning.
  bool refine_principal_point = false;
  int principal_point_min_images = 5;
  double principal_point_max_offset = 0.1;
  uint64_t seed = 1;  // RANSAC
  void check() const;
};

struct MapperReport {
  uint32_t init_image1 = 0, init_image2 = 0;
  int registered = 0, points = 0, global_bas = 0;
  bool principal_point_refined = false;  // by the final adjustment (refine_principal_point)
  double mean_reproj_error = 0, mean_track_length = 0;
};

// Registered images, points, and the means over points of their reprojection
// error and track length (COLMAP's model statistics).
void summarize(const Reconstruction& rec, MapperReport& rep);

// `rec` holds the cameras and the images (points2D filled, none registered);
// pairs are the verified matches (their inliers). On return the images that
// could be registered are, with the triangulated points. `progress` (may be
// empty) is called after each registration with (registered, total).
MapperReport map_incremental(Reconstruction& rec, const std::vector<VerifiedPair>& pairs,
                             const MapperOptions& opt, const std::function<void(int, int)>& progress = {});

// One model per set of images that shares geometry: once a model stops
// growing, the images it left out start the next, until no initial pair
// remains among them. Each model starts from `rec`'s cameras; models come
// largest first, with their reports.
struct Model {
  Reconstruction rec;
  MapperReport report;
};
std::vector<Model> map_models(const Reconstruction& rec, const std::vector<VerifiedPair>& pairs,
                              const MapperOptions& opt, const std::function<void(int, int)>& progress = {});

}  // namespace px::sfm
