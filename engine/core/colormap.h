#pragma once
// False colour for scalar images people look at: disparity, depth, errors.
#include "core/image.h"

namespace px {

// Piecewise-linear turbo-like ramp over [lo, hi] (dark blue .. dark red),
// clamped outside it; NaN and infinities are black. RGB out.
ImageU8 colorize(const ImageF& v, float lo, float hi);

}  // namespace px
