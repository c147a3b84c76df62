// engine/learn: optimisers shared by the splat and NeRF trainers.
#ifndef PX_LEARN_INTERFACE_H
#define PX_LEARN_INTERFACE_H
#include "common/interface.h"

#define PX_ADAM_WG 256
#define PX_ADAM_SEGMENTS 6  // learning-rate segments per step

// Segment s covers [seg_end[s-1], seg_end[s]) (seg_end[-1] = 0) with rate
// lr[s]; in segment head_seg, when period > 0, the first `head` floats of
// every `period` (counted from the segment start) use head_lr instead.
struct AdamPush {
  PX_ADDR params;  // [n] float, updated in place
  PX_ADDR grads;   // [n] float, zeroed after the step when zero_grads != 0
  PX_ADDR m;       // [n] float, first moment
  PX_ADDR v;       // [n] float, second moment
  PX_UINT n;       // = seg_end[segments - 1]
  PX_FLOAT beta1;
  PX_FLOAT beta2;
  PX_FLOAT eps;
  PX_FLOAT bias1;  // 1 - beta1^t
  PX_FLOAT bias2;  // 1 - beta2^t
  PX_UINT zero_grads;
  PX_UINT segments;  // 1 .. PX_ADAM_SEGMENTS
  PX_UINT seg_end[PX_ADAM_SEGMENTS];
  PX_FLOAT lr[PX_ADAM_SEGMENTS];
  PX_UINT head_seg;
  PX_UINT period;
  PX_UINT head;
  PX_FLOAT head_lr;
};

#ifdef __cplusplus
static_assert(sizeof(AdamPush) == 128 && offsetof(AdamPush, n) == 32 && offsetof(AdamPush, seg_end) == 64);
#endif
#endif
