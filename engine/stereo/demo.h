#pragma once
// End-to-end helpers shared by `parallax stereo match` and the demo stage.
#include <optional>
#include <string>

#include "core/image.h"
#include "stereo/geometry.h"
#include "stereo/stereo.h"

namespace px::gpu {
class Context;
}

namespace px::stereo {

// Writes DIR/disparity.pfm (float, NaN invalid), disparity.png (colour map,
// invalid black), confidence.png (8-bit) and, with a calibration, depth.exr
// (Z, NaN invalid) and points.ply (coloured by `left`). Returns the number of
// points written (0 without calibration).
size_t write_outputs(const std::string& dir, const Result& r, const Options& o, const ImageU8& left,
                     const Calib* calib);

// The demo stage: SGM with default options on a rectified pair, outputs in
// `outdir`, and bad-2.0 (invalid counted as bad) against `gt` (NaN/<=0 =
// unknown) returned as a fraction. The lead calls this from `parallax demo`
// once the scene generator renders the default scene's stereo pair.
struct DemoReport {
  double bad2 = 0, invalid = 0, ms = 0;
  size_t points = 0;
};
DemoReport run_demo(gpu::Context& ctx, const ImageU8& left, const ImageU8& right, const ImageF& gt,
                    const Calib* calib, const std::string& outdir, Options o = {});

}  // namespace px::stereo
