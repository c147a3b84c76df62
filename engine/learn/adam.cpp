#include "learn/adam.h"

#include <cmath>

#include "core/error.h"
#include "gpu/context.h"
#include "learn/learn_interface.h"

namespace px::learn {

void AdamOptions::check() const {
  check_option(lr >= 0 && std::isfinite(lr), "lr", "must be finite and >= 0");
  check_option(beta1 >= 0 && beta1 < 1, "beta1", "must be in [0, 1)");
  check_option(beta2 >= 0 && beta2 < 1, "beta2", "must be in [0, 1)");
  check_option(eps > 0, "eps", "must be > 0");
}

Adam::Adam(gpu::Context& ctx, uint64_t n, AdamOptions opt)
    : ctx_(ctx), n_(n), opt_(opt), m_(ctx, n * 4), v_(ctx, n * 4) {
  opt_.check();
  gpu::Stream s(ctx);
  s.fill(m_, 0);
  s.fill(v_, 0);
  s.submit_and_wait();
}

void Adam::step(gpu::Stream& s, gpu::Buffer& params, gpu::Buffer& grads, bool zero_grads, float lr) {
  params.check_range(0, n_ * 4);
  grads.check_range(0, n_ * 4);
  ++t_;
  const gpu::Kernel& k = ctx_.kernel({"learn/adam", 0, sizeof(AdamPush)});
  AdamPush p{params.address(),
             grads.address(),
             m_.address(),
             v_.address(),
             uint32_t(n_),
             lr >= 0 ? lr : opt_.lr,
             opt_.beta1,
             opt_.beta2,
             opt_.eps,
             float(1.0 - std::pow(double(opt_.beta1), double(t_))),
             float(1.0 - std::pow(double(opt_.beta2), double(t_))),
             zero_grads ? 1u : 0u};
  s.dispatch(k, gpu::grid_1d(ctx_, (n_ + PX_ADAM_WG - 1) / PX_ADAM_WG), {}, p);
}

void Adam::resize(gpu::Stream& s, uint64_t n) {
  gpu::Buffer m(ctx_, n * 4), v(ctx_, n * 4);
  s.fill(m, 0);
  s.fill(v, 0);
  uint64_t keep = std::min(n, n_) * 4;
  s.copy(m_, m, keep);
  s.copy(v_, v, keep);
  s.retire(std::move(m_));
  s.retire(std::move(v_));
  m_ = std::move(m);
  v_ = std::move(v);
  n_ = n;
}

}  // namespace px::learn
