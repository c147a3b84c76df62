#pragma once
// Dataset writers: render a scene's rigs and write ground truth.
//
// Multi-view (write_multiview), in DIR:
//   {train,val,test}/r_NNN.png          RGB(A) 8-bit colour
//   {train,val,test}/r_NNN_depth.exr    camera z in metres (0 = background)
//   {train,val,test}/r_NNN_normal.exr   world normals (RGB = xyz)
//   {train,val,test}/r_NNN_mask.png     instance ids (8-bit, 16-bit past 255 objects)
//   transforms_{train,val,test}.json    NeRF-synthetic + instant-ngp fields
//   sparse/0/{cameras,images,points3D}.txt   COLMAP text model, image root = DIR
// Stereo (write_stereo), in DIR: left.png right.png disp_left.pfm mask_occ.png
//   calib.txt, depth_left.exr depth_right.exr normal_left.exr mask_left.png,
//   transforms.json (both views).
#include <string>

#include "core/image.h"
#include "scene/scene.h"

namespace px::gpu {
class Context;
}

namespace px::scene {

struct DatasetOptions {
  int views = 0;                // 0: the rig's count
  int width = 0, height = 0;    // 0: the scene's camera
  int split[3] = {80, 10, 10};  // train/val/test percentages (sum 100)
  int points = 20000;           // COLMAP points3D sampled from the views
  int supersample = 0;          // 0: the scene's
  void check() const;           // throws px::Error naming the option
};

struct DatasetStats {
  int views = 0, width = 0, height = 0;
  int counts[3] = {0, 0, 0};
  size_t points = 0;
  double seconds = 0, gpu_ms = 0;
  float max_disparity = 0;  // stereo
};

// Views i = 0..n-1 of the split with percentages p: spread evenly (every
// view lands in the split whose quota is most behind).
std::vector<int> assign_splits(int n, const int p[3]);

DatasetStats write_multiview(gpu::Context& ctx, Scene scene, const std::string& dir, const DatasetOptions& o);
DatasetStats write_stereo(gpu::Context& ctx, Scene scene, const std::string& dir, const DatasetOptions& o);

// Stereo ground truth from the two depth maps of a rectified pair (right
// camera = left + baseline * x): disparity fx * B / z (inf = no surface), and
// the Middlebury-style occlusion mask (255 visible in the right view, 128
// occluded or out of frame, 0 no surface).
void stereo_ground_truth(const ImageF& depth_left, const ImageF& depth_right, double fx, double baseline,
                         ImageF& disparity, ImageU8& mask);

}  // namespace px::scene
