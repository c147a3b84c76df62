#pragma once
// GPU per-pixel decoding (kernels active/sl_decode, active/tof_decode); the
// CPU functions they mirror are the references the tests compare against.
#include "active/structured_light.h"
#include "active/tof.h"
#include "gpu/context.h"

namespace px::active {

Decoded decode_gpu(gpu::Context& ctx, const std::vector<ImageF>& captures, const DecodeOptions& opt);
ToFFrame demodulate4_gpu(gpu::Context& ctx, const std::vector<ImageF>& q, double freq_hz);

}  // namespace px::active
