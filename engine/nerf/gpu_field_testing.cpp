// Kernel-level entry points for the tests.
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

std::vector<float> GpuField::forward(const std::vector<std::array<float, 8>>& samples) {
  auto& b = *b_;
  uint32_t n = uint32_t(samples.size());
  ensure_capacity(std::max<uint32_t>(n, 64), 64);
  b.samples.write(samples.data(), uint64_t(n) * 32);
  b.total.write(&n, 4);
  Stream s(ctx_);
  record_field(s, b.params, b.samples, b.raw, b.total.address(), b.cap,
               {.save = true, .density_only = false});
  s.submit_and_wait();
  return b.raw.download<float>(uint64_t(n) * 4);
}

std::vector<float> GpuField::backward(const std::vector<std::array<float, 8>>& samples,
                                      const std::vector<std::array<float, 4>>& d_raw, GradMode mode) {
  auto& b = *b_;
  uint32_t n = uint32_t(samples.size());
  if (mode == GradMode::fixed && !ctx_.features().int64_atomics) throw Error("device lacks int64 atomics");
  if (mode == GradMode::atomic && !ctx_.features().float_atomic_add)
    throw Error("device lacks float atomics");
  ensure_capacity(std::max<uint32_t>(n, 64), 64);
  b.samples.write(samples.data(), uint64_t(n) * 32);
  b.d_raw.write(d_raw.data(), uint64_t(n) * 16);
  b.total.write(&n, 4);
  Stream s(ctx_);
  s.fill(b.grad_grid, 0);
  record_field(s, b.params, b.samples, b.raw, b.total.address(), b.cap,
               {.save = true, .density_only = false});
  record_backward(s, b.cap, mode, false);
  s.submit_and_wait();
  uint32_t gf = grid_floats(model_.grid);
  std::vector<float> g(gf + PX_NERF_MLP_PARAMS);
  if (mode == GradMode::fixed) {
    auto q = b.grad_grid.download<int64_t>(gf);
    for (uint32_t i = 0; i < gf; ++i) g[i] = float(double(q[i]) / PX_NERF_FIXED_SCALE);
  } else {
    b.grad_grid.read(g.data(), uint64_t(gf) * 4);
  }
  b.grad_mlp.read(g.data() + gf, PX_NERF_MLP_PARAMS * 4);
  return g;
}

std::vector<float> GpuField::activations(int k, uint32_t n) const {
  if (k < 0 || k >= 10 || !b_->acts_ok) throw Error("activations: none recorded");
  return b_->acts[k].download<float>(uint64_t(n) * kActWidth[k]);
}

std::vector<float> GpuField::composite_train(const std::vector<std::vector<RaySample>>& rays,
                                             const std::vector<Vec3>& gt, const Vec3& bg,
                                             std::vector<float>& loss) {
  auto& b = *b_;
  uint32_t n_rays = uint32_t(rays.size()), total = 0;
  for (auto& r : rays) total += uint32_t(r.size());
  ensure_capacity(std::max<uint32_t>(total, 64), std::max<uint32_t>(n_rays, 64));
  std::vector<uint32_t> info;
  std::vector<float> smp, raw;
  std::vector<uint32_t> pix;
  uint32_t off = 0;
  for (uint32_t r = 0; r < n_rays; ++r) {
    info.insert(info.end(), {off, uint32_t(rays[r].size()), 0u, r});
    for (const RaySample& s : rays[r]) {
      smp.insert(smp.end(), {0.5f, 0.5f, 0.5f, s.dt, 0.f, 0.f, 1.f, s.t});
      raw.insert(raw.end(), s.raw.begin(), s.raw.end());
    }
    off += uint32_t(rays[r].size());
    auto q = [](float v) { return uint8_t(std::lround(std::clamp(v, 0.f, 1.f) * 255.f)); };
    pix.push_back(pack_rgba(q(gt[r][0]), q(gt[r][1]), q(gt[r][2]), 255));
  }
  NerfCamera cam{};
  cam.width = n_rays;
  cam.height = 1;
  b.rcam.write(&cam, sizeof cam);
  Buffer pixels(ctx_, pix.size() * 4);
  pixels.upload(pix);
  b.rays.write(info.data(), info.size() * 4);
  b.samples.write(smp.data(), smp.size() * 4);
  b.raw.write(raw.data(), raw.size() * 4);
  Stream s(ctx_);
  s.dispatch(ctx_.kernel(shaderio::kComposite, {{PX_NERF_SPEC_TRAIN, 1}}), n_rays, {Bind(b.rcam)},
             shaderio::CompositePush{.rays = b.rays.address(),
                                     .samples = b.samples.address(),
                                     .raw = b.raw.address(),
                                     .d_raw = b.d_raw.address(),
                                     .pixels = pixels.address(),
                                     .dst = b.loss.address(),
                                     .n_rays = n_rays,
                                     .seed = 0,
                                     .grad_scale = 1.f,
                                     .loss = 0,
                                     .bg_r = bg[0],
                                     .bg_g = bg[1],
                                     .bg_b = bg[2],
                                     .random_bg = 0,
                                     .carry = 0,
                                     .carry_in = 0});
  s.submit_and_wait();
  loss = b.loss.download<float>(n_rays);
  return b.d_raw.download<float>(uint64_t(total) * 4);
}

}  // namespace px::nerf
