#pragma once
// GPU per-pixel work (kernels active/sl_decode, tof_decode, tof_flying), one
// dispatch per frame (per row chunk for large frames) except the
// flying-pixel filter (it reads neighbours' final depth, so it is a second
// dispatch in the same submit). The CPU functions they mirror are the
// references the tests compare against.
#include "active/structured_light.h"
#include "active/tof.h"
#include "gpu/context.h"

namespace px::active {

// What the structured-light decode derives from the unwrapped phase in the
// same dispatch; nullptr: not computed.
struct SlGeometry {
  const ProjectorCamera* rig = nullptr;  // depth by triangulation (as depth_from_phase)
  const ImageF* reference = nullptr;     // reference plane's unwrapped phase: height (as height_from_phase)
  ReferencePlane plane{};
};
struct SlResult {
  Decoded phase;
  ImageF depth, height;  // empty unless asked for; NaN where undefined
};

// Images larger than one storage-buffer binding are decoded in row chunks;
// max_binding > 0 lowers the chunk limit (tests).
SlResult decode_gpu(gpu::Context& ctx, const std::vector<ImageF>& captures, const DecodeOptions& opt,
                    const SlGeometry& geo, uint64_t max_binding = 0);
Decoded decode_gpu(gpu::Context& ctx, const std::vector<ImageF>& captures, const DecodeOptions& opt);

// q2 empty with one frequency (opt.f2 = 0). Frames larger than one binding
// run in row chunks (with a one-row halo for the flying-pixel filter);
// max_binding > 0 lowers the chunk limit (tests).
ToFDepth tof_depth_gpu(gpu::Context& ctx, const std::vector<ImageF>& q1, const std::vector<ImageF>& q2,
                       const ToFDepthOptions& opt, uint64_t max_binding = 0);
ToFFrame demodulate4_gpu(gpu::Context& ctx, const std::vector<ImageF>& q, double freq_hz);

}  // namespace px::active
