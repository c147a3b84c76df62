// Rendering and density queries with the inference weights.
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

ImageF GpuField::render(const NerfCamera& cam, const std::array<float, 3>& bg, ImageF* depth,
                        ImageF* opacity) {
  auto& b = *b_;
  const uint32_t W = cam.width, H = cam.height, npix = W * H;
  if (!W || !H) throw Error("nerf render: camera has no size");
  const uint32_t chunk = 16384;
  // 2^19 rows keep every per-sample array inside one binding (128 MiB).
  ensure_capacity(std::max<uint32_t>(b.cap, 1u << 19), chunk);
  b.rcam.write(&cam, sizeof cam);
  ImageF img(int(W), int(H), 3);
  if (depth) *depth = ImageF(int(W), int(H), 1);
  if (opacity) *opacity = ImageF(int(W), int(H), 1);
  Buffer out(ctx_, uint64_t(chunk) * 32);
  uint32_t prefix = opt_.infer_prefix < 0 ? 32u : uint32_t(opt_.infer_prefix);
  for (uint32_t first = 0; first < npix;) {
    uint32_t n = std::min(chunk, npix - first);
    for (;;) {
      Stream s(ctx_);
      record_march(s, false, n, 0, first, 1, b.rcam, b.cap, occ_valid_,
                   {b.rays, b.samples, b.counts, b.total});
      s.submit_and_wait();
      uint32_t total = b.counts.download<uint32_t>(1, n - 1)[0];
      if (total <= b.cap || n == 1) break;
      n = std::max(1u, n / 2);
    }
    auto kc = ctx_.kernel(shaderio::kComposite, {{PX_NERF_SPEC_TRAIN, 0}});
    auto composite = [&](Stream& s, const Buffer& rays, const Buffer& samples, const Buffer& raw,
                         bool carry_out, bool carry_in) {
      s.dispatch(kc, n, {Bind(b.rcam)},
                 shaderio::CompositePush{.rays = rays.address(),
                                         .samples = samples.address(),
                                         .raw = raw.address(),
                                         .d_raw = 0,
                                         .pixels = 0,
                                         .dst = out.address(),
                                         .n_rays = n,
                                         .seed = 0,
                                         .grad_scale = 1.f,
                                         .loss = 0,
                                         .bg_r = bg[0],
                                         .bg_g = bg[1],
                                         .bg_b = bg[2],
                                         .random_bg = 0,
                                         .carry = carry_out || carry_in ? b.carry.address() : 0,
                                         .carry_in = carry_in ? 1u : 0u});
    };
    const uint32_t marched = b.total.download<uint32_t>(1)[0];
    if (prefix == 0) {
      Stream s(ctx_);
      record_field(s, inference(), b.samples, b.raw, b.total.address(), std::max(1u, marched),
                   {.save = false, .density_only = false});
      composite(s, b.rays, b.samples, b.raw, false, false);
      s.submit_and_wait();
    } else {
      // The prefix of every ray, then the rest of the rays still open (as training's density pass).
      ensure_split(b.cap, chunk);
      Stream s(ctx_);
      record_two_phase(
          s, n, prefix, b.rays, b.samples,
          [&](Stream& st, uint32_t count) {
            record_field(st, inference(), b.s_samples, b.s_raw, b.s_total.address(), count,
                         {.save = false, .density_only = false});
          },
          [&](Stream& st, bool carry_out, bool carry_in) {
            composite(st, b.s_rays, b.s_samples, b.s_raw, carry_out, carry_in);
          });
      s.submit_and_wait();
    }
    auto o = out.download<float>(uint64_t(n) * 8);
    if (opt_.infer_prefix < 0) {  // the next chunk's prefix, from these rays
      std::vector<uint32_t> used(n);
      for (uint32_t i = 0; i < n; ++i) std::memcpy(&used[i], &o[8 * i + 5], 4);
      prefix = next_prefix(marched_counts(b.rays.download<uint32_t>(uint64_t(n) * 4)), used);
    }
    for (uint32_t i = 0; i < n; ++i) {
      uint32_t pix = first + i, x = pix % W, y = pix / W;
      for (int k = 0; k < 3; ++k) img.at(int(x), int(y), k) = o[8 * i + k];
      if (depth) depth->at(int(x), int(y)) = o[8 * i + 3];
      if (opacity) opacity->at(int(x), int(y)) = o[8 * i + 4];
    }
    first += n;
  }
  return img;
}

std::vector<float> GpuField::density(const std::vector<Vec3>& pts) {
  auto& b = *b_;
  std::vector<float> out(pts.size());
  const uint32_t chunk = 1u << 19;
  ensure_capacity(std::max(b.cap, chunk), 1);
  Buffer vals(ctx_, uint64_t(chunk) * 4);
  std::vector<float> smp(size_t(chunk) * 8);
  for (size_t first = 0; first < pts.size(); first += chunk) {
    uint32_t n = uint32_t(std::min<size_t>(chunk, pts.size() - first));
    for (uint32_t i = 0; i < n; ++i) {
      const Vec3& p = pts[first + i];
      float* q = &smp[8 * size_t(i)];
      q[0] = p[0], q[1] = p[1], q[2] = p[2], q[3] = 0, q[4] = 0, q[5] = 0, q[6] = 1, q[7] = 0;
    }
    b.samples.write(smp.data(), uint64_t(n) * 32);
    Stream s(ctx_);
    record_field(s, inference(), b.samples, vals, 0, n, {.save = false, .density_only = true});
    s.submit_and_wait();
    vals.read(out.data() + first, uint64_t(n) * 4);
  }
  return out;
}

}  // namespace px::nerf
