#include "learn/adam.h"

#include <cmath>

#include "core/error.h"
#include "core/log.h"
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
  if (n_ >= (1ull << 32))
    throw Error(strf("adam: %llu parameters (at most 2^32 - 1)", (unsigned long long)n_));
  params.check_range(0, n_ * 4);
  grads.check_range(0, n_ * 4);
  const AdamStep c = next_step();
  auto k = ctx_.kernel(shaderio::kAdam, {{PX_SPEC_ADAM_ZERO, zero_grads ? 1u : 0u}});
  s.dispatch(k, n_, {},
             shaderio::AdamPush{.params = params.address(),
                                .grads = grads.address(),
                                .m = m_.address(),
                                .v = v_.address(),
                                .n = uint32_t(n_),
                                .beta1 = c.beta1,
                                .beta2 = c.beta2,
                                .eps = c.eps,
                                .bias1 = c.bias1,
                                .bias2 = c.bias2,
                                .lr = lr >= 0 ? lr : opt_.lr});
}

AdamStep Adam::next_step() {
  ++t_;
  return {opt_.beta1, opt_.beta2, opt_.eps, float(1.0 - std::pow(double(opt_.beta1), double(t_))),
          float(1.0 - std::pow(double(opt_.beta2), double(t_)))};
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

void Adam::reset(uint64_t n, std::span<const float> m, std::span<const float> v) {
  if ((!m.empty() && m.size() != n) || (!v.empty() && v.size() != n))
    throw Error(strf("adam: reset to %llu parameters with %zu / %zu moments", (unsigned long long)n, m.size(),
                     v.size()));
  m_ = gpu::Buffer(ctx_, std::max<uint64_t>(n, 1) * 4);
  v_ = gpu::Buffer(ctx_, std::max<uint64_t>(n, 1) * 4);
  gpu::Stream s(ctx_);
  if (m.empty()) s.fill(m_, 0);
  else m_.upload(m);
  if (v.empty()) s.fill(v_, 0);
  else v_.upload(v);
  s.submit_and_wait();
  n_ = n;
}

}  // namespace px::learn
