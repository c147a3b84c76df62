#pragma once
// GpuField's buffers and helpers shared by its stage files (gpu_field*.cpp);
// not part of the public interface.
#include <cstdint>
#include <vector>

#include "gpu/buffer.h"
#include "nerf/gpu_field.h"

namespace px::nerf {

// Activation rows per sample (floats): enc, hd, cin, hc1, hc2, then the deltas.
inline constexpr uint32_t kActWidth[10] = {PX_NERF_ENC,    PX_NERF_HIDDEN, PX_NERF_CIN,  PX_NERF_HIDDEN,
                                           PX_NERF_HIDDEN, PX_NERF_HIDDEN, PX_NERF_DOUT, PX_NERF_HIDDEN,
                                           PX_NERF_HIDDEN, PX_NERF_COUT};

struct GpuField::Bufs {
  gpu::Buffer grid, params, mv, grad_grid, grad_mlp, partials;
  gpu::Buffer steps;      // u16 per grid float: its Adam step count (bias correction)
  gpu::Buffer ema;        // inference weights: EMA of params (TrainOptions::ema_decay)
  gpu::Buffer half_grid;  // fp16 copy of the grid part of params (TrainOptions::half_grid)
  gpu::Buffer acts[10];
  gpu::Buffer samples, raw, d_raw, rays, counts, total, loss;
  // Training's marched samples before compaction (rays/counts sized like rays).
  gpu::Buffer m_samples, m_raw, m_rays, m_counts, m_total, used;
  // Two-phase evaluation: one segment per ray (SplitPush) and the carry (CompositePush).
  gpu::Buffer s_samples, s_raw, s_rays, s_counts, s_total, carry;
  uint32_t s_cap = 0, s_rays_cap = 0;
  uint32_t m_cap = 0;
  gpu::Buffer cams, pixels, rcam;
  gpu::Buffer occ_density, occ_bits, occ_samples, occ_values, occ_mean;
  uint32_t cap = 0, rays_cap = 0;
  bool acts_ok = false;
};

// The sample count of each ray from its (offset, count, camera, pixel) words.
inline std::vector<uint32_t> marched_counts(const std::vector<uint32_t>& rays) {
  std::vector<uint32_t> m(rays.size() / 4);
  for (size_t r = 0; r < m.size(); ++r) m[r] = rays[4 * r + 1];
  return m;
}

}  // namespace px::nerf
