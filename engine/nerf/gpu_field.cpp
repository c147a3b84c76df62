#include "nerf/gpu_field.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"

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
  check_option(loss == 0 || loss == 1, "loss", "must be 0 (L2) or 1 (Huber)");
  check_option(occ_interval >= 1, "occ_interval", "must be >= 1");
  check_option(occ_decay > 0 && occ_decay < 1, "occ_decay", "must be in (0, 1)");
  check_option(max_steps_per_ray >= 1 && max_steps_per_ray <= 4096, "max_steps_per_ray", "must be in [1, 4096]");
  check_option(decay_interval >= 1, "decay_interval", "must be >= 1");
  check_option(ema_decay >= 0 && ema_decay < 1, "ema_decay", "must be in [0, 1)");
  check_option(infer_prefix >= -1 && infer_prefix <= 4096, "infer_prefix", "must be in [-1, 4096] (-1 auto, 0 one pass)");
}

namespace {
constexpr uint32_t kActWidth[10] = {PX_NERF_ENC, PX_NERF_HIDDEN, PX_NERF_CIN, PX_NERF_HIDDEN, PX_NERF_HIDDEN,
                                    PX_NERF_HIDDEN, PX_NERF_DOUT, PX_NERF_HIDDEN, PX_NERF_HIDDEN, PX_NERF_COUT};
}  // namespace

struct GpuField::Bufs {
  Buffer grid, params, mv, grad_grid, grad_mlp, partials;
  Buffer steps;  // u16 per grid float: its Adam step count (bias correction)
  Buffer ema;  // inference weights: EMA of params (TrainOptions::ema_decay)
  Buffer half_grid;  // fp16 copy of the grid part of params (TrainOptions::half_grid)
  Buffer acts[10];
  Buffer samples, raw, d_raw, rays, counts, total, loss;
  // Training's marched samples before compaction (rays/counts sized like rays).
  Buffer m_samples, m_raw, m_rays, m_counts, m_total, used;
  // Two-phase evaluation: one segment per ray (SplitPush) and the carry (CompositePush).
  Buffer s_samples, s_raw, s_rays, s_counts, s_total, carry;
  uint32_t s_cap = 0, s_rays_cap = 0;
  uint32_t m_cap = 0;
  Buffer cams, pixels, rcam;
  Buffer occ_density, occ_bits, occ_samples, occ_values, occ_mean;
  uint32_t cap = 0, rays_cap = 0;
  bool acts_ok = false;
};

GpuField::GpuField(gpu::Context& ctx, const Model& model) : ctx_(ctx), prim_(ctx), model_(model), b_(new Bufs) {
  auto& b = *b_;
  if (model_.params.size() != grid_floats(model_.grid) + PX_NERF_MLP_PARAMS) throw Error("GpuField: model params do not match its grid");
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
  if (ex >= 31) return uint16_t(sign | 0x7c00u);                      // overflow
  if (ex <= 0) {                                                       // subnormal or zero
    if (ex < -10) return uint16_t(sign);
    m |= 0x800000u;
    uint32_t shift = uint32_t(14 - ex), h = m >> shift, rem = m & ((1u << shift) - 1), half = 1u << (shift - 1);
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
  for (uint32_t i = 0; i < gf / 2; ++i) h[i] = uint32_t(to_half(p[2 * i])) | uint32_t(to_half(p[2 * i + 1])) << 16;
  b_->half_grid.upload(h);
}

std::vector<float> GpuField::trained_params() const { return b_->params.download<float>(model_.params.size()); }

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

void GpuField::record_field(Stream& s, const Buffer& params, Bind samples, Bind out, uint64_t count, uint32_t n,
                            bool save, bool density_only, bool half) {
  auto& b = *b_;
  if (save && !b.acts_ok) {
    for (int k = 0; k < 10; ++k) {
      uint64_t bytes = uint64_t(b.cap) * kActWidth[k] * 4;
      if (bytes > ctx_.features().max_storage_buffer_range)
        throw Error("nerf: sample capacity exceeds the storage-buffer range; lower target_samples");
      b.acts[k] = Buffer(ctx_, bytes);
    }
    b.acts_ok = true;
  }
  auto k = ctx_.kernel(shaderio::kFieldFwd, {{PX_NERF_SPEC_SAVE, save ? 1u : 0u},
                                             {PX_NERF_SPEC_DENSITY, density_only ? 1u : 0u},
                                             {PX_NERF_SPEC_HALF, half ? 1u : 0u}});
  const shaderio::FieldPush p{
      .count = count, .weights = weights_address(params), .n = n, .grid_floats = grid_floats(model_.grid)};
  auto act = [&](int i) { return save ? Bind(b.acts[i]) : out; };
  s.dispatch(k, n,
             {Bind(b.grid), Bind(params), samples, out, act(0), act(1), act(2), act(3), act(4),
              half ? Bind(b.half_grid) : Bind(params)},
             p);
}

void GpuField::record_backward(Stream& s, uint32_t cap, GradMode mode, bool stages) {
  auto& b = *b_;
  if (stages) s.stage("field_bwd");
  static constexpr const shaderio::KernelDecl<shaderio::FieldBwdPush>* decls[3] = {
      &shaderio::kFieldBwd, &shaderio::kFieldBwdAtomic, &shaderio::kFieldBwdDet};
  auto kb = ctx_.kernel(*decls[int(mode)]);
  const shaderio::FieldBwdPush p{.grid_grad = b.grad_grid.address(),
                                 .count = b.total.address(),
                                 .weights = weights_address(b.params),
                                 .cap = cap,
                                 .grid_floats = grid_floats(model_.grid)};
  auto& A = b.acts;
  s.dispatch(kb, cap,
             {Bind(b.grid), Bind(b.samples), Bind(b.d_raw), Bind(A[1]), Bind(A[3]), Bind(A[4]),
              Bind(A[5]), Bind(A[6]), Bind(A[7]), Bind(A[8]), Bind(A[9])},
             p);
  if (stages) s.stage("wgrad");
  // 16x16 dW tiles; the 4-output layer uses 4x16 (TILE = 1).
  auto kw = [&](uint32_t tile) { return ctx_.kernel(shaderio::kWgrad, {{PX_NERF_SPEC_TILE, tile}}); };
  const uint32_t outs[5] = {PX_NERF_HIDDEN, PX_NERF_DOUT, PX_NERF_HIDDEN, PX_NERF_HIDDEN, PX_NERF_COUT};
  const uint32_t ins[5] = {PX_NERF_ENC, PX_NERF_HIDDEN, PX_NERF_CIN, PX_NERF_HIDDEN, PX_NERF_HIDDEN};
  const int delta[5] = {5, 6, 7, 8, 9}, act[5] = {0, 1, 2, 3, 4};
  const uint32_t off[5] = {PX_NERF_WD1, PX_NERF_WD2, PX_NERF_WC1, PX_NERF_WC2, PX_NERF_WC3};
  for (int l = 0; l < 5; ++l) {
    const shaderio::WgradPush w{.partials = 0,
                                .grad = 0,
                                .count = b.total.address(),
                                .outs = outs[l],
                                .ins = ins[l],
                                .w_offset = off[l],
                                .pass = 0,
                                .scale = 1.f};
    uint32_t tile = outs[l] >= 16 ? 4 : 1;
    // One group per (4 * tile) x 16 tile of dW.
    s.dispatch_groups(kw(tile), gpu::Groups{(outs[l] / (4 * tile)) * (ins[l] / 16), 1, 1},
                      {Bind(A[delta[l]]), Bind(A[act[l]]), Bind(b.partials)}, w);
  }
  const shaderio::WgradPush w{.partials = b.partials.address(),
                              .grad = b.grad_mlp.address(),
                              .count = b.total.address(),
                              .outs = 0,
                              .ins = 0,
                              .w_offset = 0,
                              .pass = 1,
                              .scale = 1.f};
  s.dispatch(kw(4), PX_NERF_MLP_PARAMS / 4, {Bind(A[5]), Bind(A[0]), Bind(b.partials)}, w);  // one lane per vec4
}

void GpuField::record_adam(Stream& s, uint32_t step) {
  auto& b = *b_;
  bool det = mode_ == GradMode::fixed;
  auto k = ctx_.kernel(shaderio::kNerfAdam, {{PX_NERF_SPEC_DET, det ? 1u : 0u},
                                             {PX_NERF_SPEC_EMA, ema_on_ ? 1u : 0u},
                                             {PX_NERF_SPEC_HALF, half_on_ ? 1u : 0u}});
  // Debiased EMA (tiny-cuda-nn's): e_t = (e_{t-1} d (1 - d^(t-1)) + p_t (1 - d)) / (1 - d^t), so e_1 = p_1.
  const double d = opt_.ema_decay;
  float lr = opt_.lr;
  if (step >= opt_.decay_start) lr *= std::pow(opt_.decay_base, float((step - opt_.decay_start) / opt_.decay_interval));
  const shaderio::NerfAdamPush p{.params = b.params.address(),
                                 .grad_grid = b.grad_grid.address(),
                                 .grad_mlp = b.grad_mlp.address(),
                                 .mv = b.mv.address(),
                                 .n = uint32_t(model_.params.size()),
                                 .grid_floats = grid_floats(model_.grid),
                                 .c1 = float(1.0 / (1.0 - std::pow(double(opt_.beta1), step))),
                                 .c2 = float(1.0 / (1.0 - std::pow(double(opt_.beta2), step))),
                                 .lr = lr,
                                 .beta1 = opt_.beta1,
                                 .beta2 = opt_.beta2,
                                 .eps = opt_.eps,
                                 .grid_scale = det ? float(1.0 / PX_NERF_FIXED_SCALE) : 1.f,
                                 .l2 = opt_.l2,
                                 .ema = b.ema.address(),
                                 .ema_a = float(d * (1 - std::pow(d, step - 1))),
                                 .ema_b = float(1 - d),
                                 .ema_c = float(1 / (1 - std::pow(d, step))),
                                 .half_grid = half_on_ ? b.half_grid.address() : 0,
                                 .steps = b.steps.address()};
  s.dispatch(k, model_.params.size() / 4, {}, p);  // one invocation per vec4 of parameters
}

void GpuField::record_march(Stream& s, bool train, uint32_t n_rays, uint32_t seed, uint32_t first_pixel,
                            uint32_t n_cams, const Buffer& cams, uint32_t cap, bool use_occ, const MarchOut& out) {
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
  s.dispatch(ctx_.kernel(shaderio::kMarch, {{PX_NERF_SPEC_PASS, 0}, {PX_NERF_SPEC_TRAIN, train}}), n_rays, {}, p);
  prim_.scan(s, out.counts, out.counts, n_rays, gpu::Scalar::u32, true);
  s.dispatch(ctx_.kernel(shaderio::kMarch, {{PX_NERF_SPEC_PASS, 1}, {PX_NERF_SPEC_TRAIN, train}}), n_rays, {}, p);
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

void GpuField::record_split(Stream& s, uint32_t phase, uint32_t n_rays, uint32_t prefix, const Buffer& src_rays,
                            const Buffer& src_samples) {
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

namespace {
// The sample count of each ray from its (offset, count, camera, pixel) words.
std::vector<uint32_t> marched_counts(const std::vector<uint32_t>& rays) {
  std::vector<uint32_t> m(rays.size() / 4);
  for (size_t r = 0; r < m.size(); ++r) m[r] = rays[4 * r + 1];
  return m;
}
}  // namespace

void GpuField::record_count(Stream& s, const Buffer& rays, const Buffer& samples, const Buffer& raw, uint32_t n_rays,
                            uint32_t seed, bool carry_out, bool carry_in) {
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
      record_field(s, b.params, Bind(b.occ_samples, k * per * 32, n * 32), Bind(b.occ_values, k * per * 4, n * 4), 0,
                   uint32_t(n), false, true, half_on_);
  }
  s.dispatch(k(1), cells, {}, p);
  if (!all) s.dispatch(k(2), cells, {}, p);
  prim_.reduce(s, b.occ_density, cells, gpu::Scalar::f32, gpu::ReduceOp::sum, b.occ_mean);
  s.dispatch(k(3), cells / 32, {}, p);  // one invocation per word of bits
}

void GpuField::occupancy_update_with(const std::function<float(const Vec3&)>& density_at, uint32_t seed, bool all) {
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

namespace {
// v2 adds the grid's per-float Adam step counts; v1 files load with every
// count set to the step, which is how v1 debiased them.
constexpr char kStateMagic[8] = {'P', 'X', 'N', 'A', 'D', 'A', 'M', '2'};
constexpr char kStateMagicV1[8] = {'P', 'X', 'N', 'A', 'D', 'A', 'M', '1'};
constexpr size_t kStateHeader = 32;
}  // namespace

void GpuField::save_state(const std::filesystem::path& path) {
  const uint64_t n = model_.params.size(), step = model_.step;
  const uint32_t rays[2] = {n_rays_, 0};
  auto mv = b_->mv.download<float>(2 * n);
  auto params = b_->params.download<float>(n);
  auto steps = b_->steps.download<uint16_t>(grid_floats(model_.grid));
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(kStateMagic, 8);
    f.write(reinterpret_cast<const char*>(&n), 8);
    f.write(reinterpret_cast<const char*>(&step), 8);
    f.write(reinterpret_cast<const char*>(rays), 8);
    f.write(reinterpret_cast<const char*>(mv.data()), std::streamsize(mv.size() * 4));
    f.write(reinterpret_cast<const char*>(params.data()), std::streamsize(params.size() * 4));
    f.write(reinterpret_cast<const char*>(steps.data()), std::streamsize(steps.size() * 2));
    if (!f) fail(path.string(), "write failed");
  });
}

void GpuField::load_state(const std::filesystem::path& path) {
  const std::string p = path.string();
  if (!n_cameras_) throw Error("nerf: load_state() before set_data()");
  const std::vector<uint8_t> b = read_file(path);
  const bool v1 = b.size() >= kStateHeader && std::memcmp(b.data(), kStateMagicV1, 8) == 0;
  if (b.size() < kStateHeader || (!v1 && std::memcmp(b.data(), kStateMagic, 8) != 0))
    fail(p, "magic: not a Parallax NeRF optimizer state (PXNADAM2 or PXNADAM1)");
  uint64_t n, step;
  uint32_t rays;
  std::memcpy(&n, b.data() + 8, 8);
  std::memcpy(&step, b.data() + 16, 8);
  std::memcpy(&rays, b.data() + 24, 4);
  if (n != model_.params.size())
    fail(p, strf("n: %llu parameters, the model has %zu (another model's state?)", (unsigned long long)n,
                 model_.params.size()));
  if (step != model_.step)
    fail(p, strf("step: %llu, the model is at step %u (files from different checkpoints?)", (unsigned long long)step,
                 model_.step));
  if (rays < 1 || rays > opt_.max_rays) fail(p, strf("n_rays: %u is outside [1, %u]", rays, opt_.max_rays));
  const uint64_t gf = grid_floats(model_.grid);
  const uint64_t size = kStateHeader + 12 * n + (v1 ? 0 : 2 * gf);
  if (b.size() != size)
    fail(p, strf("size: %zu bytes, expected %llu", b.size(), (unsigned long long)size));
  b_->mv.write(b.data() + kStateHeader, 8 * n);
  b_->params.write(b.data() + kStateHeader + 8 * n, 4 * n);  // the model holds the inference (EMA) weights
  if (v1) b_->steps.upload(std::vector<uint16_t>(gf, uint16_t(std::min<uint64_t>(step, 65535))));
  else b_->steps.write(b.data() + kStateHeader + 12 * n, 2 * gf);
  n_rays_ = rays;
  if (half_on_) refresh_half();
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

bool occupancy_update_due(uint32_t step, uint32_t max_interval) {
  return step % std::clamp(step / 16, 1u, std::max(1u, max_interval)) == 0;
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
    record_field(s, b.params, b.m_samples, b.m_raw, b.m_total.address(), live, false, true, half_on_);
    s.stage("compact");
    record_count(s, b.m_rays, b.m_samples, b.m_raw, n_rays, seed, false, false);
  } else {
    // The prefix of every ray, then the rest of the rays it left open,
    // continuing T and the used count.
    record_two_phase(
        s, n_rays, prefix_, b.m_rays, b.m_samples,
        [&](Stream& st, uint32_t n) {
          st.stage("infer");
          record_field(st, b.params, b.s_samples, b.s_raw, b.s_total.address(), n, false, true, half_on_);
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
  record_field(s, b.params, b.samples, b.raw, b.total.address(), cap, true, false, half_on_);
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
  std::vector<uint32_t> used = opt_.infer_prefix < 0 ? b.used.download<uint32_t>(n_rays)
                                                     : b.used.download<uint32_t>(1, n_rays - 1);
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

ImageF GpuField::render(const NerfCamera& cam, const std::array<float, 3>& bg, ImageF* depth, ImageF* opacity) {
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
      record_march(s, false, n, 0, first, 1, b.rcam, b.cap, occ_valid_, {b.rays, b.samples, b.counts, b.total});
      s.submit_and_wait();
      uint32_t total = b.counts.download<uint32_t>(1, n - 1)[0];
      if (total <= b.cap || n == 1) break;
      n = std::max(1u, n / 2);
    }
    auto kc = ctx_.kernel(shaderio::kComposite, {{PX_NERF_SPEC_TRAIN, 0}});
    auto composite = [&](Stream& s, const Buffer& rays, const Buffer& samples, const Buffer& raw, bool carry_out,
                         bool carry_in) {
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
      record_field(s, inference(), b.samples, b.raw, b.total.address(), std::max(1u, marched), false, false);
      composite(s, b.rays, b.samples, b.raw, false, false);
      s.submit_and_wait();
    } else {
      // The prefix of every ray, then the rest of the rays still open (as training's density pass).
      ensure_split(b.cap, chunk);
      Stream s(ctx_);
      record_two_phase(
          s, n, prefix, b.rays, b.samples,
          [&](Stream& st, uint32_t count) {
            record_field(st, inference(), b.s_samples, b.s_raw, b.s_total.address(), count, false, false);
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
    record_field(s, inference(), b.samples, vals, 0, n, false, true);
    s.submit_and_wait();
    vals.read(out.data() + first, uint64_t(n) * 4);
  }
  return out;
}

std::vector<float> GpuField::forward(const std::vector<std::array<float, 8>>& samples) {
  auto& b = *b_;
  uint32_t n = uint32_t(samples.size());
  ensure_capacity(std::max<uint32_t>(n, 64), 64);
  b.samples.write(samples.data(), uint64_t(n) * 32);
  b.total.write(&n, 4);
  Stream s(ctx_);
  record_field(s, b.params, b.samples, b.raw, b.total.address(), b.cap, true, false);
  s.submit_and_wait();
  return b.raw.download<float>(uint64_t(n) * 4);
}

std::vector<float> GpuField::backward(const std::vector<std::array<float, 8>>& samples,
                                      const std::vector<std::array<float, 4>>& d_raw, GradMode mode) {
  auto& b = *b_;
  uint32_t n = uint32_t(samples.size());
  if (mode == GradMode::fixed && !ctx_.features().int64_atomics) throw Error("device lacks int64 atomics");
  if (mode == GradMode::atomic && !ctx_.features().float_atomic_add) throw Error("device lacks float atomics");
  ensure_capacity(std::max<uint32_t>(n, 64), 64);
  b.samples.write(samples.data(), uint64_t(n) * 32);
  b.d_raw.write(d_raw.data(), uint64_t(n) * 16);
  b.total.write(&n, 4);
  Stream s(ctx_);
  s.fill(b.grad_grid, 0);
  record_field(s, b.params, b.samples, b.raw, b.total.address(), b.cap, true, false);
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
                                             const std::vector<Vec3>& gt, const Vec3& bg, std::vector<float>& loss) {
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
