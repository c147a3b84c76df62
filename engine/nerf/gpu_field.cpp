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

void TrainOptions::check() const {
  check_option(target_samples >= 256 && target_samples <= 419430, "target_samples",
               "must be in [256, 419430] (1.25x capacity within one 128 MiB binding)");
  check_option(initial_rays >= 1 && initial_rays <= max_rays, "initial_rays", "must be in [1, max_rays]");
  check_option(max_rays >= 1 && max_rays <= (1u << 22), "max_rays", "must be in [1, 2^22]");
  check_option(lr > 0 && lr < 1, "lr", "must be in (0, 1)");
  check_option(beta1 >= 0 && beta1 < 1 && beta2 >= 0 && beta2 < 1, "beta1/beta2", "must be in [0, 1)");
  check_option(eps > 0, "eps", "must be > 0");
  check_option(loss == Loss::l2 || loss == Loss::huber, "loss", "must be L2 or Huber");
  check_option(occ_interval >= 1, "occ_interval", "must be >= 1");
  check_option(occ_decay > 0 && occ_decay < 1, "occ_decay", "must be in (0, 1)");
  check_option(max_steps_per_ray >= 1 && max_steps_per_ray <= 4096, "max_steps_per_ray",
               "must be in [1, 4096]");
  check_option(decay_interval >= 1, "decay_interval", "must be >= 1");
  check_option(ema_decay >= 0 && ema_decay < 1, "ema_decay", "must be in [0, 1)");
  check_option(infer_prefix >= -1 && infer_prefix <= 4096, "infer_prefix",
               "must be in [-1, 4096] (-1 auto, 0 one pass)");
}

GpuField::GpuField(gpu::Context& ctx, const Model& model)
    : ctx_(ctx), prim_(ctx), model_(model), b_(new Bufs) {
  auto& b = *b_;
  if (model_.params.size() != grid_floats(model_.grid) + PX_NERF_MLP_PARAMS)
    throw Error("GpuField: model params do not match its grid");
  uint64_t pbytes = model_.params.size() * 4;
  if (pbytes > ctx.features().max_storage_buffer_range)
    throw Error("GpuField: parameters exceed the device's storage-buffer range; lower log2_table");
  b.grid = Buffer(ctx, sizeof(NerfGrid));
  b.params = Buffer(ctx, pbytes);
  b.ema = Buffer(ctx, pbytes);
  b.mv = Buffer(ctx, pbytes * 2);
  b.steps = Buffer(ctx, uint64_t(grid_floats(model_.grid)) * 2);
  b.grad_grid = Buffer(ctx, uint64_t(grid_floats(model_.grid)) * 8);
  b.grad_mlp = Buffer(ctx, PX_NERF_MLP_PARAMS * 4);
  b.partials = Buffer(ctx, uint64_t(PX_NERF_WGRAD_CHUNKS) * PX_NERF_MLP_PARAMS * 4);
  b.total = Buffer(ctx, 16);
  uint64_t cells = model_.occ_density.size();
  b.occ_density = Buffer(ctx, cells * 4);
  b.occ_bits = Buffer(ctx, cells / 8);
  b.occ_mean = Buffer(ctx, 16);
  b.rcam = Buffer(ctx, sizeof(NerfCamera));
  upload_model();
  {
    Stream s(ctx);
    s.fill(b.mv, 0);
    s.fill(b.steps, 0);
    s.submit_and_wait();
  }
  mode_ = ctx.features().float_atomic_add ? GradMode::atomic : GradMode::cas;
}

GpuField::~GpuField() = default;

void GpuField::upload_model() {
  auto& b = *b_;
  b.grid.write(&model_.grid, sizeof(NerfGrid));
  b.params.upload(model_.params);
  b.ema.upload(model_.params);
  b.occ_density.upload(model_.occ_density);
  b.occ_bits.upload(model_.occ_bits);
  // A model that has been through an occupancy update (after step 1) uses its bits.
  occ_valid_ = model_.step >= 1;
}

namespace {
// IEEE binary16, round to nearest even (for the initial copy; Adam's
// packHalf2x16 rounding is the driver's, a last-bit difference at most).
uint16_t to_half(float f) {
  uint32_t x;
  std::memcpy(&x, &f, 4);
  uint32_t sign = (x >> 16) & 0x8000u, e = (x >> 23) & 0xffu, m = x & 0x7fffffu;
  if (e == 0xff) return uint16_t(sign | 0x7c00u | (m ? 0x200u : 0));  // inf, nan
  int ex = int(e) - 127 + 15;
  if (ex >= 31) return uint16_t(sign | 0x7c00u);  // overflow
  if (ex <= 0) {                                  // subnormal or zero
    if (ex < -10) return uint16_t(sign);
    m |= 0x800000u;
    uint32_t shift = uint32_t(14 - ex), h = m >> shift, rem = m & ((1u << shift) - 1),
             half = 1u << (shift - 1);
    if (rem > half || (rem == half && (h & 1u))) ++h;
    return uint16_t(sign | h);
  }
  uint32_t h = (uint32_t(ex) << 10) | (m >> 13), rem = m & 0x1fffu;
  if (rem > 0x1000u || (rem == 0x1000u && (h & 1u))) ++h;  // may carry into the exponent: still right
  return uint16_t(sign | h);
}
}  // namespace

void GpuField::refresh_half() {
  const uint32_t gf = grid_floats(model_.grid);
  auto p = b_->params.download<float>(gf);
  std::vector<uint32_t> h(gf / 2);
  for (uint32_t i = 0; i < gf / 2; ++i)
    h[i] = uint32_t(to_half(p[2 * i])) | uint32_t(to_half(p[2 * i + 1])) << 16;
  b_->half_grid.upload(h);
}

std::vector<float> GpuField::trained_params() const {
  return b_->params.download<float>(model_.params.size());
}

const Model& GpuField::sync() {
  auto& b = *b_;
  inference().read(model_.params.data(), model_.params.size() * 4);
  b.occ_density.read(model_.occ_density.data(), model_.occ_density.size() * 4);
  b.occ_bits.read(model_.occ_bits.data(), model_.occ_bits.size() * 4);
  if (!occ_valid_) std::fill(model_.occ_bits.begin(), model_.occ_bits.end(), 0xffffffffu);
  return model_;
}

void GpuField::ensure_capacity(uint32_t cap, uint32_t rays) {
  auto& b = *b_;
  if (cap > b.cap) {
    b.samples = Buffer(ctx_, uint64_t(cap) * 32);
    b.raw = Buffer(ctx_, uint64_t(cap) * 16);
    b.d_raw = Buffer(ctx_, uint64_t(cap) * 16);
    for (auto& a : b.acts) a = Buffer();
    b.acts_ok = false;
    b.cap = cap;
  }
  if (rays > b.rays_cap) {
    b.rays = Buffer(ctx_, uint64_t(rays) * 16);
    b.counts = Buffer(ctx_, uint64_t(rays) * 4);
    b.loss = Buffer(ctx_, uint64_t(rays) * 16);
    b.rays_cap = rays;
  }
}

uint64_t GpuField::weights_address(const Buffer& params) const {
  return params.address() + uint64_t(grid_floats(model_.grid)) * 4;
}

const Buffer& GpuField::inference() const { return ema_on_ ? b_->ema : b_->params; }

void GpuField::set_data(const Dataset& data, const TrainOptions& opt) {
  opt.check();
  if (data.pixels.empty() || data.cameras.empty()) throw Error("nerf: dataset has no images");
  opt_ = opt;
  auto& b = *b_;
  if (opt.deterministic) {
    if (!ctx_.features().int64_atomics)
      throw Error("nerf: deterministic mode needs shaderBufferInt64Atomics, which this device lacks");
    mode_ = GradMode::fixed;
  } else {
    mode_ = ctx_.features().float_atomic_add ? GradMode::atomic : GradMode::cas;
  }
  b.cams = Buffer(ctx_, data.cameras.size() * sizeof(NerfCamera));
  b.cams.write(data.cameras.data(), data.cameras.size() * sizeof(NerfCamera));
  b.pixels = Buffer(ctx_, data.pixels.size() * 4);
  b.pixels.upload(data.pixels);
  n_cameras_ = uint32_t(data.cameras.size());
  has_alpha_ = data.has_alpha;
  ema_on_ = opt.ema_decay > 0;
  n_rays_ = opt.initial_rays;
  uint32_t cap = opt.target_samples + opt.target_samples / 4;
  ensure_capacity(cap, opt.max_rays);
  // Marched samples: room for 4x the target before compaction.
  b.m_cap = 4 * opt.target_samples;
  b.m_samples = Buffer(ctx_, uint64_t(b.m_cap) * 32);
  b.m_raw = Buffer(ctx_, uint64_t(b.m_cap) * 16);
  b.m_rays = Buffer(ctx_, uint64_t(opt.max_rays) * 16);
  b.m_counts = Buffer(ctx_, uint64_t(opt.max_rays) * 4);
  b.used = Buffer(ctx_, uint64_t(opt.max_rays) * 4);
  b.m_total = Buffer(ctx_, 16);
  prefix_ = opt.infer_prefix < 0 ? 32u : uint32_t(opt.infer_prefix);
  if (opt.infer_prefix != 0) ensure_split(b.m_cap, opt.max_rays);
  occ_valid_ = model_.step >= 1;  // the first update follows step 1
  half_on_ = opt.half_grid;
  b.half_grid = half_on_ ? Buffer(ctx_, uint64_t(grid_floats(model_.grid)) * 2) : Buffer();
  if (half_on_) refresh_half();
}

StepStats GpuField::step() {
  auto& b = *b_;
  if (!n_cameras_) throw Error("nerf: step() before set_data()");
  Timer t;
  uint32_t step = ++model_.step;
  uint32_t n_rays = n_rays_, cap = b.cap;
  uint32_t seed = model_.config.seed * 7919u + step;
  // Submit 1 marches, so that the field pass over the marched samples is
  // sized by their count (several times the trained batch early on).
  Stream s0(ctx_);
  s0.stage("clear");  // only the words the gradient mode uses: int64 fixed point, or float
  s0.fill(b.grad_grid, 0, 0, uint64_t(grid_floats(model_.grid)) * (mode_ == GradMode::fixed ? 8 : 4));
  s0.stage("march");
  record_march(s0, true, n_rays, seed, 0, n_cameras_, b.cams, b.m_cap, occ_valid_,
               {b.m_rays, b.m_samples, b.m_counts, b.m_total});
  s0.submit_and_wait();
  timings_ = s0.timings();
  const uint32_t marched = b.m_counts.download<uint32_t>(1, n_rays - 1)[0];
  const uint32_t live = std::max(1u, std::min(marched, b.m_cap));

  // Density only: which samples compositing uses depends on transmittance
  // alone, and the trained ones get the full forward below (the colour MLP
  // is two thirds of the field's FMAs).
  Stream s(ctx_);
  if (prefix_ == 0) {
    s.stage("infer");
    record_field(s, b.params, b.m_samples, b.m_raw, b.m_total.address(), live,
                 {.save = false, .density_only = true, .half = half_on_});
    s.stage("compact");
    record_count(s, b.m_rays, b.m_samples, b.m_raw, n_rays, seed, false, false);
  } else {
    // The prefix of every ray, then the rest of the rays it left open,
    // continuing T and the used count.
    record_two_phase(
        s, n_rays, prefix_, b.m_rays, b.m_samples,
        [&](Stream& st, uint32_t n) {
          st.stage("infer");
          record_field(st, b.params, b.s_samples, b.s_raw, b.s_total.address(), n,
                       {.save = false, .density_only = true, .half = half_on_});
        },
        [&](Stream& st, bool carry_out, bool carry_in) {
          st.stage("compact");
          record_count(st, b.s_rays, b.s_samples, b.s_raw, n_rays, seed, carry_out, carry_in);
        });
  }
  prim_.scan(s, b.used, b.used, n_rays, gpu::Scalar::u32, true);
  s.dispatch(ctx_.kernel(shaderio::kCompact), n_rays, {},
             shaderio::CompactPush{.src_rays = b.m_rays.address(),
                                   .src_samples = b.m_samples.address(),
                                   .used = b.used.address(),
                                   .rays = b.rays.address(),
                                   .samples = b.samples.address(),
                                   .total = b.total.address(),
                                   .n_rays = n_rays,
                                   .cap = cap});
  s.stage("field_fwd");
  record_field(s, b.params, b.samples, b.raw, b.total.address(), cap,
               {.save = true, .density_only = false, .half = half_on_});
  s.stage("composite");
  const shaderio::CompositePush cp{.rays = b.rays.address(),
                                   .samples = b.samples.address(),
                                   .raw = b.raw.address(),
                                   .d_raw = b.d_raw.address(),
                                   .pixels = b.pixels.address(),
                                   .dst = b.loss.address(),
                                   .n_rays = n_rays,
                                   .seed = seed,
                                   .grad_scale = 1.f / float(n_rays),
                                   .loss = uint32_t(opt_.loss),
                                   .bg_r = opt_.bg[0],
                                   .bg_g = opt_.bg[1],
                                   .bg_b = opt_.bg[2],
                                   .random_bg = (has_alpha_ && opt_.random_bg) ? 1u : 0u,
                                   .carry = 0,
                                   .carry_in = 0};
  s.dispatch(ctx_.kernel(shaderio::kComposite, {{PX_NERF_SPEC_TRAIN, 1}}), n_rays, {Bind(b.cams)}, cp);
  record_backward(s, cap, mode_, true);
  s.stage("adam");
  record_adam(s, step);
  bool occ_now = occupancy_update_due(step, opt_.occ_interval);
  if (occ_now) {
    s.stage("occupancy");
    record_occupancy(s, seed, true, step < kOccDenseSteps);
  }
  s.submit_and_wait();
  for (const auto& t : s.timings()) timings_.push_back(t);
  if (occ_now) occ_valid_ = true;
  StepStats st;
  st.rays = n_rays;
  st.marched = marched;
  st.samples = b.total.download<uint32_t>(1)[0];
  // The used samples per ray (an inclusive scan): their total, and with an
  // automatic prefix the next step's, from these rays.
  std::vector<uint32_t> used =
      opt_.infer_prefix < 0 ? b.used.download<uint32_t>(n_rays) : b.used.download<uint32_t>(1, n_rays - 1);
  const uint32_t wanted = used.back();
  auto loss = b.loss.download<float>(n_rays);
  double l = 0;
  for (float x : loss) l += x;
  st.loss = float(l / n_rays);
  if (opt_.infer_prefix < 0) {
    for (uint32_t r = n_rays; r-- > 1;) used[r] -= used[r - 1];
    prefix_ = next_prefix(marched_counts(b.m_rays.download<uint32_t>(uint64_t(n_rays) * 4)), used);
  }
  // Adaptive ray count: the used samples towards the target, the marched
  // ones within their buffer.
  double used_per_ray = std::max(1e-3, double(wanted) / n_rays);
  double marched_per_ray = std::max(1e-3, double(marched) / n_rays);
  double next = std::min(double(opt_.target_samples) / used_per_ray, 0.9 * b.m_cap / marched_per_ray);
  n_rays_ = uint32_t(std::clamp(next, 64.0, double(opt_.max_rays)));
  n_rays_ = std::max(64u, n_rays_ / 64 * 64);
  st.ms = t.ms();
  return st;
}

}  // namespace px::nerf
