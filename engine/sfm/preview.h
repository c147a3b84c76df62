#pragma once
// What a person looks at after `parallax sfm`: the points coloured from the
// images, and a top view of the model (points, camera centres and viewing
// directions) as a PNG.
#include <string>

#include "sfm/types.h"

namespace px::sfm {

// Each point's colour: the mean of its observations' pixels in the images under `image_dir`.
void color_points(Reconstruction& rec, const std::string& image_dir);

// An orthographic view along the model's least-spread axis (the cameras' and
// points' third principal axis: "up" for a walk around an object or a street).
void write_preview(const std::string& path, const Reconstruction& rec, int size = 1024);

}  // namespace px::sfm
