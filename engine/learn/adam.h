#pragma once
// Adam on the GPU for one parameter group (a float buffer and its gradient).
// The moments live here; step() records one fused dispatch into a stream.
#include <cstdint>

#include "gpu/buffer.h"
#include "gpu/stream.h"

namespace px::learn {

struct AdamOptions {
  float lr = 1e-3f;
  float beta1 = 0.9f;
  float beta2 = 0.999f;
  float eps = 1e-8f;  // instant-ngp uses 1e-15
  void check() const;
};

class Adam {
 public:
  Adam(gpu::Context& ctx, uint64_t n, AdamOptions opt = {});

  // One step on params[0..n) using grads[0..n); zeroes grads when asked.
  // `lr` overrides the options' rate for schedules (< 0 keeps it).
  void step(gpu::Stream& s, gpu::Buffer& params, gpu::Buffer& grads, bool zero_grads = true, float lr = -1.f);
  // Resizes the moments (new entries start at zero; kept entries keep theirs).
  void resize(gpu::Stream& s, uint64_t n);
  uint64_t size() const { return n_; }
  uint64_t steps() const { return t_; }
  AdamOptions& options() { return opt_; }
  gpu::Buffer& first_moment() { return m_; }
  gpu::Buffer& second_moment() { return v_; }

 private:
  gpu::Context& ctx_;
  uint64_t n_, t_ = 0;
  AdamOptions opt_;
  gpu::Buffer m_, v_;
};

}  // namespace px::learn
