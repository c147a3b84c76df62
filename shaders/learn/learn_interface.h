// engine/learn: optimisers shared by the splat and NeRF trainers.
#ifndef PX_LEARN_INTERFACE_H
#define PX_LEARN_INTERFACE_H
#include "common/interface.h"

#define PX_ADAM_WG 256

struct AdamPush {
  PX_ADDR params;  // [n] float, updated in place
  PX_ADDR grads;   // [n] float, zeroed after the step when zero_grads != 0
  PX_ADDR m;       // [n] float, first moment
  PX_ADDR v;       // [n] float, second moment
  PX_UINT n;
  PX_FLOAT lr;
  PX_FLOAT beta1;
  PX_FLOAT beta2;
  PX_FLOAT eps;
  PX_FLOAT bias1;  // 1 - beta1^t
  PX_FLOAT bias2;  // 1 - beta2^t
  PX_UINT zero_grads;
};

#ifdef __cplusplus
static_assert(sizeof(AdamPush) == 64 && offsetof(AdamPush, n) == 32);
#endif
#endif
