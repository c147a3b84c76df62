// engine/learn: optimisers shared by the splat and NeRF trainers.
#ifndef PX_LEARN_INTERFACE_H
#define PX_LEARN_INTERFACE_H
#include "common/interface.h"

#define PX_ADAM_WG 256
#define PX_ADAM_SEGMENTS 6  // learning-rate segments per step
#define PX_SPEC_ADAM_ZERO 0 // spec constant: 1 = zero the gradient after the step

// One dispatch per segment [begin, begin + n) with rate lr; when period > 0,
// the first `head` floats of every `period` (counted from begin) use head_lr.
// Uniform rates, the zeroing as a spec constant and a division-free period
// test keep the kernel at its loads and stores (lavapipe scalarises integer
// division and dynamically indexed push constants, and runs both sides of a
// branch).
struct AdamPush {
  PX_ADDR params;  // [total] float, updated in place
  PX_ADDR grads;   // [total] float
  PX_ADDR m;       // [total] float, first moment
  PX_ADDR v;       // [total] float, second moment
  PX_UINT begin;   // first float of the segment
  PX_UINT n;       // floats in the segment
  PX_FLOAT beta1;
  PX_FLOAT beta2;
  PX_FLOAT eps;
  PX_FLOAT bias1;  // 1 - beta1^t
  PX_FLOAT bias2;  // 1 - beta2^t
  PX_FLOAT lr;
  PX_UINT period;
  PX_UINT head;
  PX_FLOAT head_lr;
  PX_FLOAT inv_period;  // 1 / period
};

#ifdef __cplusplus
static_assert(sizeof(AdamPush) == 80 && offsetof(AdamPush, begin) == 32);
#endif
#endif
