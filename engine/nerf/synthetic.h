#pragma once
// A small analytic scene for tests, the benchmark and the demo: two spheres
// with smooth colours (from their normals) in the unit cube, seen by cameras
// on a ring above and below, RGBA with alpha = coverage.
#include <array>

#include "core/image.h"
#include "nerf/dataset.h"

namespace px::nerf {

// Cameras look at (0.5, 0.5, 0.5) from distance `radius` (grid space).
NerfCamera look_at_camera(const std::array<float, 3>& eye, int width, int height, float fov_x);
Dataset make_sphere_scene(int n_views, int size, uint32_t seed = 1);
// Ground truth of one camera: RGB over background bg, [0,1]; with bg[0] < 0
// straight RGBA instead (alpha = coverage).
ImageF render_sphere_scene(const NerfCamera& cam, const std::array<float, 3>& bg);
// True if p (grid space) is inside one of the spheres.
bool sphere_scene_inside(const std::array<float, 3>& p, float margin = 0.f);

}  // namespace px::nerf
