// engine/learn: the GPU Adam step (the splat trainer fuses the same update,
// shaders/learn/adam.glsl, into its backward pass).
#ifndef PX_LEARN_INTERFACE_H
#define PX_LEARN_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_ADAM_WG 256
#define PX_SPEC_ADAM_ZERO 0 // spec constant: 1 = zero the gradient after the step

// One dispatch over [0, n) with rate lr; the zeroing is a spec constant, as
// lavapipe runs both sides of a branch.
struct AdamPush {
  PX_ADDR params;  // [total] float, updated in place
  PX_ADDR grads;   // [total] float
  PX_ADDR m;       // [total] float, first moment
  PX_ADDR v;       // [total] float, second moment
  PX_UINT n;       // parameters
  PX_FLOAT beta1;
  PX_FLOAT beta2;
  PX_FLOAT eps;
  PX_FLOAT bias1;  // 1 - beta1^t
  PX_FLOAT bias2;  // 1 - beta2^t
  PX_FLOAT lr;
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(AdamPush) == 64 && offsetof(AdamPush, n) == 32);

// One invocation per parameter.
inline constexpr KernelDecl<AdamPush> kAdam{"learn/adam", 0, {PX_ADAM_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
