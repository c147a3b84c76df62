// Ray marching and the two-phase (split) inference of the density pass and rendering.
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

void GpuField::record_march(Stream& s, bool train, uint32_t n_rays, uint32_t seed, uint32_t first_pixel,
                            uint32_t n_cams, const Buffer& cams, uint32_t cap, bool use_occ,
                            const MarchOut& out) {
  auto& b = *b_;
  const Config& c = model_.config;
  const shaderio::MarchPush p{.cameras = cams.address(),
                              .occ_bits = use_occ ? b.occ_bits.address() : 0,
                              .rays = out.rays.address(),
                              .samples = out.samples.address(),
                              .counts = out.counts.address(),
                              .total = out.total.address(),
                              .n_rays = n_rays,
                              .n_cameras = n_cams,
                              .seed = seed,
                              .cap = cap,
                              .occ_res = c.occ_res,
                              .cascades = c.cascades(),
                              .max_steps = opt_.max_steps_per_ray,
                              .first_pixel = first_pixel,
                              .cone_angle = c.cone_angle,
                              .min_step = c.min_step(),
                              .near = 0.f,
                              .aabb_scale = c.aabb_scale};
  s.dispatch(ctx_.kernel(shaderio::kMarch, {{PX_NERF_SPEC_PASS, 0}, {PX_NERF_SPEC_TRAIN, train}}), n_rays, {},
             p);
  prim_.scan(s, out.counts, out.counts, n_rays, gpu::Scalar::u32, true);
  s.dispatch(ctx_.kernel(shaderio::kMarch, {{PX_NERF_SPEC_PASS, 1}, {PX_NERF_SPEC_TRAIN, train}}), n_rays, {},
             p);
}

void GpuField::ensure_split(uint32_t cap, uint32_t rays) {
  auto& b = *b_;
  if (cap > b.s_cap) {
    b.s_samples = Buffer(ctx_, uint64_t(cap) * 32);
    b.s_raw = Buffer(ctx_, uint64_t(cap) * 16);
    b.s_cap = cap;
  }
  if (rays > b.s_rays_cap) {
    b.s_rays = Buffer(ctx_, uint64_t(rays) * 16);
    b.s_counts = Buffer(ctx_, uint64_t(rays) * 4);
    b.carry = Buffer(ctx_, uint64_t(rays) * 32);
    b.s_rays_cap = rays;
  }
  if (!b.s_total.size()) b.s_total = Buffer(ctx_, 16);
}

void GpuField::record_split(Stream& s, uint32_t phase, uint32_t n_rays, uint32_t prefix,
                            const Buffer& src_rays, const Buffer& src_samples) {
  auto& b = *b_;
  const shaderio::SplitPush p{.src_rays = src_rays.address(),
                              .src_samples = src_samples.address(),
                              .carry = b.carry.address(),
                              .counts = b.s_counts.address(),
                              .rays = b.s_rays.address(),
                              .samples = b.s_samples.address(),
                              .total = b.s_total.address(),
                              .n_rays = n_rays,
                              .prefix = prefix,
                              .phase = phase};
  s.dispatch(ctx_.kernel(shaderio::kSplit, {{PX_NERF_SPEC_PASS, 0}}), n_rays, {}, p);
  prim_.scan(s, b.s_counts, b.s_counts, n_rays, gpu::Scalar::u32, true);
  s.dispatch(ctx_.kernel(shaderio::kSplit, {{PX_NERF_SPEC_PASS, 1}}), n_rays, {}, p);
}

void GpuField::record_two_phase(Stream& s, uint32_t n_rays, uint32_t prefix, const Buffer& rays,
                                const Buffer& samples, const std::function<void(Stream&, uint32_t)>& field,
                                const std::function<void(Stream&, bool, bool)>& composite) {
  // Each field pass is sized by a read of its segment's count: the field
  // kernel has no early exit, so a dead lane costs as much as a live one.
  auto submit = [&](const std::function<void(Stream&)>& record) {
    Stream sp(ctx_);
    record(sp);
    sp.submit_and_wait();
    for (const auto& t : sp.timings()) timings_.push_back(t);
    return b_->s_total.download<uint32_t>(1)[0];
  };
  const uint32_t head = submit([&](Stream& sp) {
    sp.stage("split");
    record_split(sp, 0, n_rays, prefix, rays, samples);
  });
  const uint32_t rest = submit([&](Stream& sp) {
    field(sp, std::max(1u, head));
    composite(sp, true, false);
    sp.stage("split");
    record_split(sp, 1, n_rays, prefix, rays, samples);
  });
  if (rest) field(s, rest);
  composite(s, false, true);
}

void GpuField::record_count(Stream& s, const Buffer& rays, const Buffer& samples, const Buffer& raw,
                            uint32_t n_rays, uint32_t seed, bool carry_out, bool carry_in) {
  auto& b = *b_;
  const shaderio::CompositePush p{.rays = rays.address(),
                                  .samples = samples.address(),
                                  .raw = raw.address(),
                                  .d_raw = 0,
                                  .pixels = 0,
                                  .dst = b.used.address(),
                                  .n_rays = n_rays,
                                  .seed = seed,
                                  .grad_scale = 1.f,
                                  .loss = 0,
                                  .bg_r = 0.f,
                                  .bg_g = 0.f,
                                  .bg_b = 0.f,
                                  .random_bg = 0,
                                  .carry = carry_out || carry_in ? b.carry.address() : 0,
                                  .carry_in = carry_in ? 1u : 0u};
  s.dispatch(ctx_.kernel(shaderio::kComposite, {{PX_NERF_SPEC_TRAIN, 2}}), n_rays, {Bind(b.cams)}, p);
}

uint32_t next_prefix(const std::vector<uint32_t>& marched, const std::vector<uint32_t>& used) {
  static constexpr uint32_t kCandidates[] = {4, 8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256};
  uint64_t all = 0;
  for (uint32_t m : marched) all += m;
  uint64_t best_cost = all - all / 10;  // the split's copies, syncs and COUNT pass
  uint32_t best = 0;
  for (uint32_t k : kCandidates) {
    uint64_t cost = 0;
    for (size_t r = 0; r < marched.size(); ++r)
      cost += std::min(marched[r], k) + (used[r] > k ? marched[r] - k : 0u);
    if (cost < best_cost) best_cost = cost, best = k;
  }
  return best;
}

}  // namespace px::nerf
