#pragma once
// Turntable paths for `splat orbit` and `nerf orbit`: where to put the eye,
// and around what.
#include <array>
#include <vector>

namespace px::geometry {

using Point3f = std::array<float, 3>;

// The middle of the box from the 5th to the 95th percentile of the points on
// each axis, and the 90th percentile of their distances to it: a centre and
// size that a few outliers (floaters) do not move, and that a dense part (a
// ground plate) does not pull off the middle. Needs at least one point.
void robust_centre(const std::vector<Point3f>& pts, Point3f& centre, float& r90);

// The distance at which a sphere of radius r fills a view of horizontal
// field of view fov_deg, with a 25 % margin.
float orbit_radius(float r, float fov_deg);

// `frames` eyes evenly around `centre` at `radius`, `elevation_deg` above the
// plane normal to the world up axis (`up_axis` 1 = y, 2 = z). Frame 0 sits on
// the +x side; z-up turns from +x towards +y, y-up from +x towards +z.
std::vector<Point3f> orbit_eyes(const Point3f& centre, float radius, float elevation_deg, int frames,
                                int up_axis);

}  // namespace px::geometry
