// The occupancy grid: its update passes and schedule.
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

// One sample point (32 B) and one value per occupancy cell.
void GpuField::ensure_occ_scratch(uint32_t cells) {
  auto& b = *b_;
  if (b.occ_samples.size() < uint64_t(cells) * 32) {
    b.occ_samples = Buffer(ctx_, uint64_t(cells) * 32);
    b.occ_values = Buffer(ctx_, uint64_t(cells) * 4);
  }
}

shaderio::OccPush GpuField::occ_push(uint32_t seed, bool all) const {
  const auto& b = *b_;
  const Config& c = model_.config;
  return {.density = b.occ_density.address(),
          .bits = b.occ_bits.address(),
          .samples = b.occ_samples.address(),
          .values = b.occ_values.address(),
          .mean = b.occ_mean.address(),
          .res = c.occ_res,
          .cascades = c.cascades(),
          .seed = seed,
          .all = all ? 1u : 0u,
          .decay = opt_.occ_decay,
          .min_step = c.min_step(),
          .threshold = opt_.occ_threshold};
}

void GpuField::record_occupancy(Stream& s, uint32_t seed, bool use_field, bool all) {
  auto& b = *b_;
  const Config& c = model_.config;
  uint32_t cells = uint32_t(model_.occ_density.size());
  ensure_occ_scratch(cells);
  const shaderio::OccPush p = occ_push(seed, all);
  auto k = [&](uint32_t pass) { return ctx_.kernel(shaderio::kOccUpdate, {{PX_NERF_SPEC_PASS, pass}}); };
  if (use_field) {
    // The sparse set draws among the cells above the current threshold
    // (occupancy_update_with draws its own samples).
    if (!all) prim_.reduce(s, b.occ_density, cells, gpu::Scalar::f32, gpu::ReduceOp::sum, b.occ_mean);
    s.dispatch(k(0), cells, {}, p);
    // One dispatch per cascade keeps each binding under maxStorageBufferRange.
    uint64_t per = uint64_t(c.occ_res) * c.occ_res * c.occ_res, n = all ? per : per / 2;
    for (uint32_t k = 0; k < c.cascades(); ++k)
      record_field(s, b.params, Bind(b.occ_samples, k * per * 32, n * 32),
                   Bind(b.occ_values, k * per * 4, n * 4), 0, uint32_t(n),
                   {.save = false, .density_only = true, .half = half_on_});
  }
  s.dispatch(k(1), cells, {}, p);
  if (!all) s.dispatch(k(2), cells, {}, p);
  prim_.reduce(s, b.occ_density, cells, gpu::Scalar::f32, gpu::ReduceOp::sum, b.occ_mean);
  s.dispatch(k(3), cells / 32, {}, p);  // one invocation per word of bits
}

void GpuField::occupancy_update_with(const std::function<float(const Vec3&)>& density_at, uint32_t seed,
                                     bool all) {
  auto& b = *b_;
  const Config& c = model_.config;
  uint32_t cells = uint32_t(model_.occ_density.size());
  ensure_occ_scratch(cells);
  {
    Stream s(ctx_);
    if (!all) prim_.reduce(s, b.occ_density, cells, gpu::Scalar::f32, gpu::ReduceOp::sum, b.occ_mean);
    s.dispatch(ctx_.kernel(shaderio::kOccUpdate, {{PX_NERF_SPEC_PASS, 0}}), cells, {}, occ_push(seed, all));
    s.submit_and_wait();
  }
  const uint32_t per = c.occ_res * c.occ_res * c.occ_res;
  auto smp = b.occ_samples.download<float>(uint64_t(cells) * 8);
  std::vector<float> vals(cells);
  for (uint32_t i = 0; i < cells; ++i)
    if (all || i % per < per / 2) vals[i] = density_at({smp[8 * i], smp[8 * i + 1], smp[8 * i + 2]});
  b.occ_values.upload(vals);
  Stream s(ctx_);
  record_occupancy(s, seed, false, all);
  s.submit_and_wait();
  occ_valid_ = true;
  sync();
}

bool occupancy_update_due(uint32_t step, uint32_t max_interval) {
  return step % std::clamp(step / 16, 1u, std::max(1u, max_interval)) == 0;
}

}  // namespace px::nerf
