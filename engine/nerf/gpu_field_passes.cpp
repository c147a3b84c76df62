// The field on the GPU: the MLP forward and backward passes and the Adam step.
#include "nerf/gpu_field.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"
#include "nerf/gpu_field_internal.h"

namespace px::nerf {
using gpu::Bind;
using gpu::Buffer;
using gpu::Stream;

void GpuField::record_field(Stream& s, const Buffer& params, Bind samples, Bind out, uint64_t count,
                            uint32_t n, FieldPass pass) {
  auto& b = *b_;
  if (pass.save && !b.acts_ok) {
    for (int k = 0; k < 10; ++k) {
      uint64_t bytes = uint64_t(b.cap) * kActWidth[k] * 4;
      if (bytes > ctx_.features().max_storage_buffer_range)
        throw Error("nerf: sample capacity exceeds the storage-buffer range; lower target_samples");
      b.acts[k] = Buffer(ctx_, bytes);
    }
    b.acts_ok = true;
  }
  auto k = ctx_.kernel(shaderio::kFieldFwd, {{PX_NERF_SPEC_SAVE, pass.save ? 1u : 0u},
                                             {PX_NERF_SPEC_DENSITY, pass.density_only ? 1u : 0u},
                                             {PX_NERF_SPEC_HALF, pass.half ? 1u : 0u}});
  const shaderio::FieldPush p{
      .count = count, .weights = weights_address(params), .n = n, .grid_floats = grid_floats(model_.grid)};
  auto act = [&](int i) { return pass.save ? Bind(b.acts[i]) : out; };
  s.dispatch(k, n,
             {Bind(b.grid), Bind(params), samples, out, act(0), act(1), act(2), act(3), act(4),
              pass.half ? Bind(b.half_grid) : Bind(params)},
             p);
}

void GpuField::record_backward(Stream& s, uint32_t cap, GradMode mode, bool stages) {
  auto& b = *b_;
  if (stages) s.stage("field_bwd");
  static constexpr const shaderio::KernelDecl<shaderio::FieldBwdPush>* decls[3] = {
      &shaderio::kFieldBwd, &shaderio::kFieldBwdAtomic, &shaderio::kFieldBwdDet};
  auto kb = ctx_.kernel(*decls[int(mode)]);
  const shaderio::FieldBwdPush p{.grid_grad = b.grad_grid.address(),
                                 .count = b.total.address(),
                                 .weights = weights_address(b.params),
                                 .cap = cap,
                                 .grid_floats = grid_floats(model_.grid)};
  auto& A = b.acts;
  s.dispatch(kb, cap,
             {Bind(b.grid), Bind(b.samples), Bind(b.d_raw), Bind(A[1]), Bind(A[3]), Bind(A[4]), Bind(A[5]),
              Bind(A[6]), Bind(A[7]), Bind(A[8]), Bind(A[9])},
             p);
  if (stages) s.stage("wgrad");
  // 16x16 dW tiles; the 4-output layer uses 4x16 (TILE = 1).
  auto kw = [&](uint32_t tile) { return ctx_.kernel(shaderio::kWgrad, {{PX_NERF_SPEC_TILE, tile}}); };
  const uint32_t outs[5] = {PX_NERF_HIDDEN, PX_NERF_DOUT, PX_NERF_HIDDEN, PX_NERF_HIDDEN, PX_NERF_COUT};
  const uint32_t ins[5] = {PX_NERF_ENC, PX_NERF_HIDDEN, PX_NERF_CIN, PX_NERF_HIDDEN, PX_NERF_HIDDEN};
  const int delta[5] = {5, 6, 7, 8, 9}, act[5] = {0, 1, 2, 3, 4};
  const uint32_t off[5] = {PX_NERF_WD1, PX_NERF_WD2, PX_NERF_WC1, PX_NERF_WC2, PX_NERF_WC3};
  for (int l = 0; l < 5; ++l) {
    const shaderio::WgradPush w{.partials = 0,
                                .grad = 0,
                                .count = b.total.address(),
                                .outs = outs[l],
                                .ins = ins[l],
                                .w_offset = off[l],
                                .pass = 0,
                                .scale = 1.f};
    uint32_t tile = outs[l] >= 16 ? 4 : 1;
    // One group per (4 * tile) x 16 tile of dW.
    s.dispatch_groups(kw(tile), gpu::Groups{(outs[l] / (4 * tile)) * (ins[l] / 16), 1, 1},
                      {Bind(A[delta[l]]), Bind(A[act[l]]), Bind(b.partials)}, w);
  }
  const shaderio::WgradPush w{.partials = b.partials.address(),
                              .grad = b.grad_mlp.address(),
                              .count = b.total.address(),
                              .outs = 0,
                              .ins = 0,
                              .w_offset = 0,
                              .pass = 1,
                              .scale = 1.f};
  s.dispatch(kw(4), PX_NERF_MLP_PARAMS / 4, {Bind(A[5]), Bind(A[0]), Bind(b.partials)},
             w);  // one lane per vec4
}

void GpuField::record_adam(Stream& s, uint32_t step) {
  auto& b = *b_;
  bool det = mode_ == GradMode::fixed;
  auto k = ctx_.kernel(shaderio::kNerfAdam, {{PX_NERF_SPEC_DET, det ? 1u : 0u},
                                             {PX_NERF_SPEC_EMA, ema_on_ ? 1u : 0u},
                                             {PX_NERF_SPEC_HALF, half_on_ ? 1u : 0u}});
  // Debiased EMA (tiny-cuda-nn's): e_t = (e_{t-1} d (1 - d^(t-1)) + p_t (1 - d)) / (1 - d^t), so e_1 = p_1.
  const double d = opt_.ema_decay;
  float lr = opt_.lr;
  if (step >= opt_.decay_start)
    lr *= std::pow(opt_.decay_base, float((step - opt_.decay_start) / opt_.decay_interval));
  const shaderio::NerfAdamPush p{.params = b.params.address(),
                                 .grad_grid = b.grad_grid.address(),
                                 .grad_mlp = b.grad_mlp.address(),
                                 .mv = b.mv.address(),
                                 .n = uint32_t(model_.params.size()),
                                 .grid_floats = grid_floats(model_.grid),
                                 .c1 = float(1.0 / (1.0 - std::pow(double(opt_.beta1), step))),
                                 .c2 = float(1.0 / (1.0 - std::pow(double(opt_.beta2), step))),
                                 .lr = lr,
                                 .beta1 = opt_.beta1,
                                 .beta2 = opt_.beta2,
                                 .eps = opt_.eps,
                                 .grid_scale = det ? float(1.0 / PX_NERF_FIXED_SCALE) : 1.f,
                                 .l2 = opt_.l2,
                                 .ema = b.ema.address(),
                                 .ema_a = float(d * (1 - std::pow(d, step - 1))),
                                 .ema_b = float(1 - d),
                                 .ema_c = float(1 / (1 - std::pow(d, step))),
                                 .half_grid = half_on_ ? b.half_grid.address() : 0,
                                 .steps = b.steps.address()};
  s.dispatch(k, model_.params.size() / 4, {}, p);  // one invocation per vec4 of parameters
}

}  // namespace px::nerf
