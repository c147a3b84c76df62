#pragma once
// What a person looks at after `parallax sfm`: the points coloured from the
// images, and a top view of the model (points, camera centres and viewing
// directions) as a PNG.
#include <string>

#include "sfm/types.h"

namespace px::sfm {

// Each point's colour: the mean of its observations' pixels in the images under `image_dir`.
void color_points(Reconstruction& rec, const std::string& image_dir);

// A top view: orthographic along the cameras' mean up direction (photos are
// taken mostly upright), oriented by the model's principal axis.
void write_preview(const std::string& path, const Reconstruction& rec, int size = 1024);

}  // namespace px::sfm
