#pragma once
// GPU undistort-rectify (kernel calib/rectify): the map is computed per
// output pixel on the fly and the source sampled bilinearly. Matches
// remap_bilinear(src, rectify_map(...)) to float precision.
#include "calib/rectify.h"
#include "gpu/context.h"

namespace px::calib {

// Any number of channels. For plain undistortion pass Rr = I and P = [K_new | 0].
ImageF rectify_gpu(gpu::Context& ctx, const ImageF& src, const Camera& cam, const Mat3& Rr, const Mat34& P,
                   int width, int height, float border = 0.f);

}  // namespace px::calib
