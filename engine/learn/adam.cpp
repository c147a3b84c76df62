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
  const AdamSegment all{n_, lr >= 0 ? lr : opt_.lr};
  step_segments(s, params, grads, std::span<const AdamSegment>(&all, 1), zero_grads);
}

void Adam::step_segments(gpu::Stream& s, gpu::Buffer& params, gpu::Buffer& grads, std::span<const AdamSegment> segs,
                         bool zero_grads) {
  if (segs.empty() || segs.size() > PX_ADAM_SEGMENTS || segs.back().end != n_ || n_ >= (1ull << 32))
    throw Error(strf("adam: %zu segments ending at %llu for %llu parameters (1..%d segments, the last ending at "
                     "the size, < 2^32)",
                     segs.size(), (unsigned long long)(segs.empty() ? 0 : segs.back().end), (unsigned long long)n_,
                     PX_ADAM_SEGMENTS));
  params.check_range(0, n_ * 4);
  grads.check_range(0, n_ * 4);
  for (size_t k = 1; k < segs.size(); ++k)
    if (segs[k].end < segs[k - 1].end) throw Error("adam: segment ends must increase");
  for (const AdamSegment& g : segs)
    if (g.period >= (1u << 16) || g.head > g.period)
      throw Error(strf("adam: segment period %u (head %u) must be < 65536 and >= head", g.period, g.head));
  ++t_;
  AdamPush p{};
  p.params = params.address();
  p.grads = grads.address();
  p.m = m_.address();
  p.v = v_.address();
  p.beta1 = opt_.beta1;
  p.beta2 = opt_.beta2;
  p.eps = opt_.eps;
  p.bias1 = float(1.0 - std::pow(double(opt_.beta1), double(t_)));
  p.bias2 = float(1.0 - std::pow(double(opt_.beta2), double(t_)));
  const gpu::Kernel& k = ctx_.kernel({"learn/adam", 0, sizeof(AdamPush), {{PX_SPEC_ADAM_ZERO, zero_grads ? 1u : 0u}}});
  uint64_t begin = 0;
  for (const AdamSegment& g : segs) {
    p.begin = uint32_t(begin);
    p.n = uint32_t(g.end - begin);
    p.lr = g.lr;
    p.period = g.period, p.head = g.head, p.head_lr = g.head_lr;
    p.inv_period = g.period ? 1.f / float(g.period) : 0.f;
    if (p.n) s.dispatch(k, gpu::grid_1d(ctx_, (p.n + PX_ADAM_WG - 1) / PX_ADAM_WG), {}, p);
    begin = g.end;
  }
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
    throw Error(strf("adam: reset to %llu parameters with %zu / %zu moments", (unsigned long long)n, m.size(), v.size()));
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
