#include "splat/renderer.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/probe.h"
#include "splat/splat_interface.h"

namespace px::splat {

using shaderio::ProjectedSplat;
using shaderio::SplatFrame;
using shaderio::SplatPush;

std::array<float, 3> Camera::center() const {
  return {-(R[0] * t[0] + R[3] * t[1] + R[6] * t[2]), -(R[1] * t[0] + R[4] * t[1] + R[7] * t[2]),
          -(R[2] * t[0] + R[5] * t[1] + R[8] * t[2])};
}

Camera Camera::from_c2w_opengl(const float m[16], float fx, float fy, float cx, float cy, int w, int h) {
  // c2w rows: [R | C]; OpenGL -> OpenCV flips camera y and z: R_cv = R_gl * diag(1, -1, -1).
  Camera c;
  float Rcw[9];
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) Rcw[r * 3 + k] = m[r * 4 + k] * (k == 0 ? 1.f : -1.f);
  float C[3] = {m[3], m[7], m[11]};
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) c.R[r * 3 + k] = Rcw[k * 3 + r];  // transpose
  for (int r = 0; r < 3; ++r) c.t[r] = -(c.R[r * 3] * C[0] + c.R[r * 3 + 1] * C[1] + c.R[r * 3 + 2] * C[2]);
  c.fx = fx, c.fy = fy, c.cx = cx, c.cy = cy, c.width = w, c.height = h;
  return c;
}

Camera Camera::look_at(const std::array<float, 3>& eye, const std::array<float, 3>& target,
                       const std::array<float, 3>& up, float fx, int w, int h) {
  auto sub = [](auto a, auto b) { return std::array<float, 3>{a[0] - b[0], a[1] - b[1], a[2] - b[2]}; };
  auto cross = [](auto a, auto b) {
    return std::array<float, 3>{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                                a[0] * b[1] - a[1] * b[0]};
  };
  auto norm = [](std::array<float, 3> a) {
    float l = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    return std::array<float, 3>{a[0] / l, a[1] / l, a[2] / l};
  };
  auto z = norm(sub(target, eye));  // forward
  auto x = norm(cross(z, up));      // right (y down = -up)
  auto y = cross(z, x);
  Camera c;
  for (int k = 0; k < 3; ++k) c.R[k] = x[k], c.R[3 + k] = y[k], c.R[6 + k] = z[k];
  for (int r = 0; r < 3; ++r)
    c.t[r] = -(c.R[r * 3] * eye[0] + c.R[r * 3 + 1] * eye[1] + c.R[r * 3 + 2] * eye[2]);
  c.fx = c.fy = fx, c.cx = w * 0.5f, c.cy = h * 0.5f, c.width = w, c.height = h;
  return c;
}

Renderer::Renderer(gpu::Context& ctx) : ctx_(ctx), prim_(ctx), sort_(ctx) {
  uint32_t sg = ctx.features().subgroup_size;
  if (sg < 8 || sg > PX_SPLAT_TILE_PIXELS || PX_SPLAT_TILE_PIXELS % sg != 0)
    throw Error(strf("splat: subgroup size %u unsupported (8 to 256, dividing 256)", sg));
  frame_ = gpu::Buffer(ctx, sizeof(SplatFrame), gpu::Memory::upload);
}

void Renderer::set_model(const Model& m) {
  m.check();
  n_ = m.size();
  degree_ = m.sh_degree;
  K_ = m.coeffs();
  auto flat = m.flatten();
  uint64_t nf = std::max<uint64_t>(flat.size(), 1);
  params_ = gpu::Buffer(ctx_, nf * 4);
  grads_ = gpu::Buffer();  // allocated by the first backward pass that writes gradients
  if (!flat.empty()) params_.upload(flat);
  uint64_t n1 = std::max<uint64_t>(n_, 1);
  proj_ = gpu::Buffer(ctx_, n1 * sizeof(ProjectedSplat));
  counts_ = gpu::Buffer(ctx_, n1 * 4);
  offsets_ = gpu::Buffer(ctx_, n1 * 4);
  densify_ = gpu::Buffer(ctx_, n1 * 8);
  g2d_ = gpu::Buffer(ctx_, n1 * 4 * PX_SPLAT_G2D);
  gpu::Stream s(ctx_);
  s.fill(densify_, 0);
  s.submit_and_wait();
}

Model Renderer::download_model() const {
  Model m;
  m.sh_degree = degree_;
  m.resize(n_);
  if (n_) m.unflatten(params_.download<float>(m.param_floats()));
  return m;
}

uint32_t Renderer::tile_bits() const {
  uint32_t tiles = uint32_t(((cam_.width + 15) / 16) * ((cam_.height + 15) / 16));
  return std::max(1u, uint32_t(std::bit_width(tiles - 1)));
}
// At most 16384^2 pixels (prepare): 2^20 tiles leave 12 bits for the depth.
static_assert(32 - 20 >= PX_SPLAT_DEPTH_MIN_BITS);
uint32_t Renderer::depth_key_bits() const {
  return std::min<uint32_t>(PX_SPLAT_DEPTH_SPAN, 32 - tile_bits());
}
uint32_t Renderer::key_bits() const { return tile_bits() + depth_key_bits(); }

void Renderer::write_frame() {
  SplatFrame f{};
  uint64_t N = n_;
  f.means = params_.address();
  f.scales = params_.address(N * 3 * 4);
  f.quats = params_.address(N * 6 * 4);
  f.opacities = params_.address(N * 10 * 4);
  f.sh = params_.address(N * 11 * 4);
  f.grads = grads_.valid() ? grads_.address() : 0;
  f.proj = proj_.address();
  f.counts = counts_.address();
  f.offsets = offsets_.address();
  f.keys = keys_.valid() ? keys_.address() : 0;
  f.vals = vals_.valid() ? vals_.address() : 0;
  f.isect_gid = gid_.valid() ? gid_.address() : 0;
  f.ranges = ranges_.address();
  f.out_color = out_color_.address();
  f.out_depth = out_depth_.address();
  f.out_last = out_last_.address();
  f.grad_image = grad_image_.address();
  f.g2d = g2d_.address();
  f.g2d_isect = g2d_isect_.valid() ? g2d_isect_.address() : 0;
  f.densify = densify_.address();
  f.target = target_.address();
  f.loss_parts = loss_parts_.address();
  std::memcpy(f.rot, cam_.R.data(), 36);
  std::memcpy(f.trans, cam_.t.data(), 12);
  auto c = cam_.center();
  std::memcpy(f.campos, c.data(), 12);
  f.fx = cam_.fx, f.fy = cam_.fy, f.cx = cam_.cx, f.cy = cam_.cy;
  f.lim_x = 1.3f * 0.5f * float(cam_.width) / cam_.fx;
  f.lim_y = 1.3f * 0.5f * float(cam_.height) / cam_.fy;
  std::memcpy(f.bg, opt_.background.data(), 12);
  f.l1_weight = 0;
  f.n = uint32_t(n_);
  f.width = uint32_t(cam_.width), f.height = uint32_t(cam_.height);
  f.tiles_x = (f.width + PX_SPLAT_TILE - 1) / PX_SPLAT_TILE;
  f.tiles_y = (f.height + PX_SPLAT_TILE - 1) / PX_SPLAT_TILE;
  f.sh_degree = std::min(opt_.sh_degree, degree_);
  f.sh_coeffs = K_;
  f.flags =
      opt_.antialiased ? PX_SPLAT_ANTIALIASED : 0u;  // deterministic mode: spec constant PX_SPEC_SPLAT_DET
  f.n_isect = uint32_t(m_);
  f.key_depth_bits = depth_key_bits();
  frame_.write(&f, sizeof f);
}

uint64_t Renderer::prepare(const Camera& cam, const RenderOptions& o) {
  if (cam.width <= 0 || cam.height <= 0 || cam.width > 16384 || cam.height > 16384)
    throw Error(strf("splat: image size %dx%d out of range", cam.width, cam.height));
  if (n_ > (1u << 30)) throw Error("splat: more than 2^30 Gaussians");
  cam_ = cam;
  opt_ = o;
  uint64_t P = pixels();
  uint32_t tiles = ((cam.width + 15) / 16) * ((cam.height + 15) / 16);
  gpu::Stream s(ctx_);
  gpu::ensure_size(s, out_color_, P * 16);
  gpu::ensure_size(s, out_depth_, P * 4);
  gpu::ensure_size(s, out_last_, P * 4);
  gpu::ensure_size(s, grad_image_, P * 16);
  gpu::ensure_size(s, target_, P * 16);
  gpu::ensure_size(s, loss_parts_, ((P + PX_SPLAT_WG - 1) / PX_SPLAT_WG) * 8);
  gpu::ensure_size(s, ranges_, uint64_t(tiles) * 8);
  m_ = 0;
  prepare_ms_.clear();
  write_frame();
  if (n_ == 0) return 0;
  const SplatPush push{.frame = frame_.address(), .n = uint32_t(n_)};
  s.stage("projection");
  const uint64_t pbytes = param_floats() * 4;
  const bool bind = gpu::use_bindings(ctx_, opt_.bindings, pbytes, "splat project_fwd");
  s.dispatch(
      ctx_.kernel(shaderio::kProjectFwd, {{PX_SPEC_SPLAT_BIND, bind ? 1u : 0u}}), n_,
      {gpu::clamped_bind(ctx_, params_, pbytes), gpu::clamped_bind(ctx_, proj_, n_ * sizeof(ProjectedSplat)),
       gpu::clamped_bind(ctx_, counts_, n_ * 4)},
      push);
  prim_.scan(s, counts_, offsets_, n_, gpu::Scalar::u32, true);
  s.submit_and_wait();
  prepare_ms_ = s.timings();
  uint32_t total = 0;
  offsets_.read(&total, 4, (n_ - 1) * 4);
  m_ = total;
  uint64_t M = std::max<uint64_t>(m_, 1);
  if (!keys_.valid() || keys_.size() < M * 4) {
    uint64_t cap = M + M / 4 + 1024;
    keys_ = gpu::Buffer(ctx_, cap * 4);
    vals_ = gpu::Buffer(ctx_, cap * 4);
    gid_ = gpu::Buffer(ctx_, cap * 4);
  }
  if (opt_.deterministic && (!g2d_isect_.valid() || g2d_isect_.size() < M * 4 * PX_SPLAT_G2D))
    g2d_isect_ = gpu::Buffer(ctx_, (M + M / 4 + 1024) * 4 * PX_SPLAT_G2D);
  write_frame();
  return m_;
}

void Renderer::record_forward(gpu::Stream& s) {
  SplatPush push{.frame = frame_.address(), .n = uint32_t(n_)};
  s.fill(ranges_, 0);
  uint32_t tiles = uint32_t(ranges_.size() / 8);
  if (m_ > 0) {
    s.stage("binning");
    s.dispatch(ctx_.kernel(shaderio::kEmitKeys), n_, {}, push);
    s.stage("sort");
    sort_.sort(s, keys_, &vals_, m_, false, key_bits());
    push.n = uint32_t(m_);
    s.dispatch(ctx_.kernel(shaderio::kTileRanges), m_, {}, push);
  }
  s.stage("blend");
  push.n = tiles;
  s.dispatch_groups(raster_kernel(shaderio::kRasterizeFwd), gpu::grid_1d(ctx_, tiles), {},
                    push);  // a tile per group
}

void Renderer::record_l1(gpu::Stream& s, float weight) {
  // l1_weight lives in the frame: patch that one float.
  frame_.write(&weight, 4, offsetof(SplatFrame, l1_weight));
  s.stage("loss");
  s.dispatch(ctx_.kernel(shaderio::kLossL1), pixels(), {},
             SplatPush{.frame = frame_.address(), .n = pixels()});
}

void record_dssim(gpu::Context& ctx, gpu::Stream& s, const gpu::Buffer& pred, const gpu::Buffer& target,
                  gpu::Buffer& grad, gpu::Buffer& tmp, gpu::Buffer& mom, gpu::Buffer& parts, uint32_t w,
                  uint32_t h, float weight, int bindings) {
  uint64_t P = uint64_t(w) * h;
  pred.check_range(0, P * 16);
  target.check_range(0, P * 16);
  grad.check_range(0, P * 16);
  tmp.check_range(0, P * 60);
  mom.check_range(0, P * 60);
  parts.check_range(0, P * 4);
  const shaderio::SplatSsimPush push{.pred = pred.address(),
                                     .target = target.address(),
                                     .tmp = tmp.address(),
                                     .mom = mom.address(),
                                     .grad = grad.address(),
                                     .parts = parts.address(),
                                     .width = w,
                                     .height = h,
                                     .weight = weight};
  const uint32_t bind = gpu::use_bindings(ctx, bindings, P * 60, strf("splat D-SSIM at %ux%u", w, h).c_str());
  auto b = [&](const gpu::Buffer& x, uint64_t bytes) { return gpu::clamped_bind(ctx, x, bytes); };
  auto runs = [](uint64_t len, uint64_t lines) {
    return lines * ((len + PX_SPLAT_SSIM_RUN - 1) / PX_SPLAT_SSIM_RUN);
  };
  for (uint32_t pass = 0; pass < 4; ++pass) {
    uint64_t threads = pass == 1 || pass == 3 ? runs(h, w) : runs(w, h);
    s.dispatch(ctx.kernel(shaderio::kLossSsim, {{PX_SPEC_SSIM_PASS, pass}, {PX_SPEC_SSIM_BIND, bind}}),
               threads,
               {b(pred, P * 16), b(target, P * 16), b(tmp, P * 60), b(mom, P * 60), b(grad, P * 16),
                b(parts, P * 4)},
               push);
  }
}

void Renderer::record_dssim(gpu::Stream& s, float weight) {
  uint64_t P = pixels();
  gpu::ensure_size(s, ssim_tmp_, P * 60);
  gpu::ensure_size(s, ssim_mom_, P * 60);
  gpu::ensure_size(s, ssim_parts_, P * 4);
  s.stage("loss");
  splat::record_dssim(ctx_, s, out_color_, target_, grad_image_, ssim_tmp_, ssim_mom_, ssim_parts_,
                      cam_.width, cam_.height, weight, opt_.bindings);
}

// Blending kernels: one workgroup = one full subgroup per tile.
gpu::TypedKernel<SplatPush> Renderer::raster_kernel(const shaderio::KernelDecl<SplatPush>& decl) const {
  uint32_t sg = ctx_.features().subgroup_size;
  return ctx_.kernel(decl, {{PX_SPEC_SPLAT_WG, sg}, {PX_SPEC_SPLAT_DET, opt_.deterministic ? 1u : 0u}}, sg);
}

void Renderer::record_backward(gpu::Stream& s, const BackwardOptions& o) {
  if (n_ == 0) return;
  uint32_t tiles = uint32_t(ranges_.size() / 8);
  const SplatPush push{.frame = frame_.address(), .n = tiles};
  s.stage("backward");
  if (m_ > 0) {
    if (opt_.deterministic) s.fill(g2d_isect_, 0, 0, m_ * 4 * PX_SPLAT_G2D);
    else s.fill(g2d_, 0);
    bool native = ctx_.features().float_atomic_add && !opt_.force_cas && !opt_.deterministic;
    s.dispatch_groups(raster_kernel(native ? shaderio::kRasterizeBwd : shaderio::kRasterizeBwdCas),
                      gpu::grid_1d(ctx_, tiles), {}, push);  // a tile per group
  }
  const bool adam = o.m && o.v;
  if (!adam && !grads_.valid()) {
    grads_ = gpu::Buffer(ctx_, param_floats() * 4);
    write_frame();  // the frame's gradient addresses
  }
  shaderio::SplatBwdPush p{};
  p.frame = frame_.address();
  p.n = uint32_t(n_);
  p.opacity_reg = o.opacity_reg / float(n_);
  p.scale_reg = o.scale_reg / float(3 * n_);
  if (adam) {
    o.m->check_range(0, param_floats() * 4);
    o.v->check_range(0, param_floats() * 4);
    p.m = o.m->address();
    p.v = o.v->address();
    p.beta1 = o.adam.beta1, p.beta2 = o.adam.beta2, p.eps = o.adam.eps, p.bias1 = o.adam.bias1,
    p.bias2 = o.adam.bias2;
    p.lr_means = o.lr_means, p.lr_scales = o.lr_scales, p.lr_quats = o.lr_quats;
    p.lr_opacities = o.lr_opacities, p.lr_dc = o.lr_dc, p.lr_rest = o.lr_rest;
  }
  const uint32_t ka = std::min(K_, (opt_.sh_degree + 1) * (opt_.sh_degree + 1));
  const uint64_t pbytes = param_floats() * 4;
  const gpu::Buffer& g2d = opt_.deterministic ? g2d_isect_ : g2d_;
  const uint64_t g2d_bytes = opt_.deterministic ? m_ * 4 * PX_SPLAT_G2D : n_ * 4 * PX_SPLAT_G2D;
  const bool bind = gpu::use_bindings(ctx_, opt_.bindings, std::max(pbytes, g2d_bytes), "splat project_bwd");
  auto b = [&](const gpu::Buffer* x, uint64_t bytes) {
    return gpu::clamped_bind(ctx_, x && x->valid() ? *x : params_, bytes);
  };
  s.stage(adam ? "project_bwd+adam" : "project_bwd");
  s.dispatch(ctx_.kernel(shaderio::kProjectBwd, {{PX_SPEC_SPLAT_K, K_},
                                                 {PX_SPEC_SPLAT_DET, opt_.deterministic ? 1u : 0u},
                                                 {PX_SPEC_SPLAT_ADAM, adam ? 1u : 0u},
                                                 {PX_SPEC_SPLAT_KA, ka},
                                                 {PX_SPEC_SPLAT_BIND, bind ? 1u : 0u}}),
             n_,
             {b(&params_, pbytes), b(o.m, pbytes), b(o.v, pbytes), b(&grads_, pbytes), b(&g2d, g2d_bytes),
              b(&counts_, n_ * 4), b(&offsets_, n_ * 4), b(&densify_, n_ * 8)},
             p);
}

void Renderer::record_mcmc(gpu::Stream& s, uint32_t seed, float noise) {
  if (n_ == 0) return;
  s.stage("mcmc");
  s.dispatch(
      ctx_.kernel(shaderio::kMcmc), n_, {},
      shaderio::SplatMcmcPush{.frame = frame_.address(), .n = uint32_t(n_), .seed = seed, .noise = noise});
}

RenderImages Renderer::download_images() const {
  RenderImages r;
  r.color = ImageF(cam_.width, cam_.height, 4);
  r.depth = ImageF(cam_.width, cam_.height, 1);
  out_color_.read(r.color.data(), uint64_t(pixels()) * 16);
  out_depth_.read(r.depth.data(), uint64_t(pixels()) * 4);
  return r;
}

RenderImages Renderer::render(const Camera& cam, const RenderOptions& o) {
  prepare(cam, o);
  gpu::Stream s(ctx_);
  record_forward(s);
  s.submit_and_wait();
  return download_images();
}

void Renderer::forward_backward(const Camera& cam, const RenderOptions& o, const ImageF& dl,
                                const BackwardOptions& bo) {
  prepare(cam, o);
  if (dl.width() != cam.width || dl.height() != cam.height || dl.channels() < 3)
    throw Error("splat: gradient image must be W x H x (3|4)");
  std::vector<float> g(size_t(pixels()) * 4, 0.f);
  for (int y = 0; y < dl.height(); ++y)
    for (int x = 0; x < dl.width(); ++x)
      for (int c = 0; c < 3; ++c) g[(size_t(y) * cam.width + x) * 4 + c] = dl.at(x, y, c);
  grad_image_.upload(g);
  gpu::Stream s(ctx_);
  record_forward(s);
  record_backward(s, bo);
  s.submit_and_wait();
}

std::vector<float> Renderer::gradients() const {
  if (!grads_.valid()) throw Error("splat: gradients() before a backward pass that writes gradients");
  return grads_.download<float>(param_floats());
}
std::vector<ProjectedSplat> Renderer::projected() const { return proj_.download<ProjectedSplat>(n_); }
std::vector<uint32_t> Renderer::tiles_touched() const { return counts_.download<uint32_t>(n_); }
std::vector<uint32_t> Renderer::sorted_keys() const { return keys_.download<uint32_t>(m_); }
std::vector<uint32_t> Renderer::sorted_gaussians() const {
  auto v = vals_.download<uint32_t>(m_);
  auto g = gid_.download<uint32_t>(m_);
  std::vector<uint32_t> out(m_);
  for (uint64_t i = 0; i < m_; ++i) out[i] = g[v[i]];
  return out;
}
std::vector<uint32_t> Renderer::tile_ranges() const { return ranges_.download<uint32_t>(ranges_.size() / 4); }

uint64_t Renderer::bytes_allocated() const {
  uint64_t b = 0;
  for (const gpu::Buffer* x :
       {&frame_, &params_, &grads_, &proj_, &counts_, &offsets_, &densify_, &g2d_, &keys_, &vals_, &gid_,
        &g2d_isect_, &ranges_, &out_color_, &out_depth_, &out_last_, &grad_image_, &target_, &loss_parts_})
    b += x->valid() ? x->size() : 0;
  return b;
}

}  // namespace px::splat
