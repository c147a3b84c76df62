// engine/active kernels: per-pixel structured-light and iToF decoding.
// Shared by GLSL and C++.
#ifndef PX_ACTIVE_INTERFACE_H
#define PX_ACTIVE_INTERFACE_H
#include "common/interface.h"

#define PX_ACTIVE_WG 256

// CPU reference: active::decode.
struct SlDecodePush {
  PX_ADDR captures;    // [(steps + bits) * n] float, capture-major
  PX_ADDR wrapped;     // [n] float, [0, 2 pi)
  PX_ADDR unwrapped;   // [n] float, NaN where invalid
  PX_ADDR modulation;  // [n] float
  PX_ADDR offset;      // [n] float
  PX_UINT n;
  PX_UINT steps;
  PX_UINT bits;
  PX_FLOAT min_modulation;
};

// CPU reference: active::demodulate4.
struct TofDecodePush {
  PX_ADDR q;          // [4 * n] float: the 0, 90, 180, 270 degree images
  PX_ADDR phase;      // [n] float
  PX_ADDR amplitude;  // [n] float
  PX_ADDR offset;     // [n] float
  PX_ADDR depth;      // [n] float
  PX_UINT n;
  PX_FLOAT scale;     // c / (4 pi f): metres per radian
};

#ifdef __cplusplus
static_assert(sizeof(SlDecodePush) == 56 && offsetof(SlDecodePush, n) == 40);
static_assert(sizeof(TofDecodePush) == 48 && offsetof(TofDecodePush, n) == 40);
#endif
#endif
