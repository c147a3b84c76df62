#include "splat/trainer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <optional>
#include <sstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "geometry/camera.h"
#include "gpu/context.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "learn/metrics.h"
#include "splat/splat_interface.h"

namespace px::splat {
namespace fs = std::filesystem;

void TrainOptions::check() const {
  check_option(iters >= 1, "--iters", "must be >= 1");
  check_option(sh_degree <= 3, "--sh-degree", "must be 0..3");
  check_option(init_points >= 1, "--init-points", "must be >= 1");
  check_option(max_gaussians == 0 || max_gaussians >= init_points, "--max-gaussians",
               "must be 0 or >= the initial count");
  check_option(densify_every >= 1, "densify_every", "must be >= 1");
  check_option(ssim_weight >= 0 && ssim_weight <= 1, "--ssim-weight", "must be in [0, 1]");
  check_option(!mcmc || max_gaussians > 0, "--mcmc", "needs --max-gaussians (the cap it grows to)");
  check_option(mcmc_grow >= 1, "mcmc_grow", "must be >= 1");
}

Trainer::Trainer(gpu::Context& ctx, const Dataset& data, const TrainOptions& opt, const Model* init)
    : ctx_(ctx), data_(data), opt_(opt), r_(ctx), adam_(ctx, 1, {0.f, 0.9f, 0.999f, 1e-15f}), rng_(opt.seed) {
  opt_.check();
  if (data.train.empty()) throw Error("splat train: no training views");
  Model m;
  if (init) {
    m = *init;
    if (m.sh_degree != opt.sh_degree) {  // re-layout SH to the asked degree
      Model n;
      n.sh_degree = opt.sh_degree;
      n.resize(m.size());
      n.means = m.means, n.scales = m.scales, n.quats = m.quats, n.opacities = m.opacities;
      uint32_t kk = std::min(m.coeffs(), n.coeffs());
      for (size_t i = 0; i < m.size(); ++i)
        for (uint32_t k = 0; k < kk; ++k)
          for (int c = 0; c < 3; ++c) n.sh[(i * n.coeffs() + k) * 3 + c] = m.sh[(i * m.coeffs() + k) * 3 + c];
      m = std::move(n);
    }
  } else {
    float b = opt.init_box;
    m = random_model(opt.init_points, {-b, -b, -b, b, b, b}, opt.sh_degree, opt.seed + 1);
  }
  r_.set_model(m);
  adam_.reset(m.param_floats());
  order_.resize(data.train.size());
}

void Trainer::set_iteration(uint32_t it) {
  it_ = it;
  active_sh_ = opt_.sh_every ? std::min(opt_.sh_degree, it / opt_.sh_every) : 0;
}

StepStats Trainer::step() {
  if (order_pos_ == 0) {
    std::iota(order_.begin(), order_.end(), 0u);
    std::shuffle(order_.begin(), order_.end(), rng_);
  }
  const View& v = data_.train[order_[order_pos_]];
  order_pos_ = (order_pos_ + 1) % order_.size();
  ++it_;
  if (opt_.sh_every && it_ % opt_.sh_every == 0 && active_sh_ < opt_.sh_degree) ++active_sh_;

  RenderOptions ro;
  ro.background = data_.background;
  ro.sh_degree = active_sh_;
  ro.antialiased = opt_.antialiased;
  ro.deterministic = opt_.deterministic;
  r_.prepare(v.cam, ro);
  const uint32_t P = r_.pixels();
  {
    float* t = static_cast<float*>(r_.target().mapped());
    std::vector<float> tmp;
    if (!t) tmp.resize(size_t(P) * 4), t = tmp.data();
    for (uint32_t i = 0; i < P; ++i) {
      for (int c = 0; c < 3; ++c) t[i * 4 + c] = v.rgb.data()[i * 3 + c];
      t[i * 4 + 3] = 1.f;
    }
    if (!tmp.empty()) r_.target().upload(tmp);
  }
  gpu::Stream s(ctx_);
  r_.record_forward(s);
  const float lam = opt_.ssim_weight;
  r_.record_l1(s, (1.f - lam) / (3.f * float(P)));
  if (lam > 0) r_.record_dssim(s, lam);

  // The Adam step runs inside the backward pass (BackwardOptions); position
  // lr decays log-linearly (the reference's schedule).
  double tfrac = std::min(1.0, double(it_) / double(std::max(1u, opt_.iters)));
  float lr_pos = float(std::exp(std::log(opt_.lr_pos) * (1 - tfrac) + std::log(opt_.lr_pos_final) * tfrac)) *
                 data_.extent;
  if (r_.size() > 0) {
    BackwardOptions bo;
    if (opt_.mcmc) bo.opacity_reg = opt_.mcmc_opacity_reg, bo.scale_reg = opt_.mcmc_scale_reg;
    bo.m = &adam_.first_moment();
    bo.v = &adam_.second_moment();
    bo.adam = adam_.next_step();
    bo.lr_means = lr_pos, bo.lr_scales = opt_.lr_scale, bo.lr_quats = opt_.lr_rot;
    bo.lr_opacities = opt_.lr_opacity, bo.lr_dc = opt_.lr_dc, bo.lr_rest = opt_.lr_rest;
    r_.record_backward(s, bo);
    if (opt_.mcmc) r_.record_mcmc(s, uint32_t(it_) * 0x9E3779B9u ^ opt_.seed, lr_pos * opt_.mcmc_noise_lr);
  }
  s.submit_and_wait();

  StepStats st;
  st.stage_ms = r_.prepare_timings();
  for (auto& t : s.timings()) st.stage_ms.push_back(t);
  st.intersections = r_.intersections();
  auto parts = r_.loss_parts().download<float>(((P + 255) / 256) * 2);
  double l1 = 0, se = 0;
  for (size_t i = 0; i < parts.size(); i += 2) l1 += parts[i], se += parts[i + 1];
  st.loss = (1 - lam) * l1 / (3.0 * P);
  if (lam > 0) {
    auto sp = r_.ssim_parts().download<float>(P);
    double ss = 0;
    for (float x : sp) ss += x;
    st.loss += lam * (1 - ss / (3.0 * P));
  }
  double mse = se / (3.0 * P);
  st.psnr = mse > 0 ? -10 * std::log10(mse) : 99;

  if (opt_.mcmc) {
    if (it_ > opt_.densify_from && it_ < opt_.mcmc_until && it_ % opt_.densify_every == 0) relocate();
  } else if (it_ >= opt_.densify_from && it_ <= opt_.densify_until && it_ % opt_.densify_every == 0)
    densify();
  else if (opt_.opacity_reset_every && it_ % opt_.opacity_reset_every == 0 && it_ <= opt_.densify_until)
    densify();
  st.gaussians = r_.size();
  return st;
}

ImageF Trainer::render(const Camera& cam) {
  RenderOptions ro;
  ro.background = data_.background;
  ro.sh_degree = active_sh_;
  ro.antialiased = opt_.antialiased;
  RenderImages im = r_.render(cam, ro);
  ImageF rgb(cam.width, cam.height, 3);
  for (size_t i = 0; i < rgb.pixels(); ++i)
    for (int c = 0; c < 3; ++c) rgb.data()[i * 3 + c] = std::clamp(im.color.data()[i * 4 + c], 0.f, 1.f);
  return rgb;
}

std::pair<double, double> Trainer::evaluate(const std::vector<View>& views) {
  double ps = 0, ss = 0;
  for (const View& v : views) {
    ImageF im = render(v.cam);
    ps += learn::psnr(im, v.rgb);
    ss += learn::ssim(im, v.rgb);
  }
  return {ps / std::max<size_t>(1, views.size()), ss / std::max<size_t>(1, views.size())};
}

double run_demo(const std::string& dataset_dir, const std::string& out_dir, uint32_t iters) {
  // Half resolution and 10k Gaussians keep it to minutes on lavapipe.
  Dataset d = load_dataset(dataset_dir, 0.5f, true);
  if (d.test.empty()) fail(dataset_dir, "no val/test split for the held-out view");
  d.test.resize(1);
  TrainOptions o;
  o.iters = iters;
  o.init_points = 10000;
  o.deterministic = true;  // a stable score: float-atomic order alone moves it by 3 dB at 500 iterations
  o.densify_every = 100;
  o.densify_from = std::min(o.densify_from, iters / 2);
  // Start from the dataset's sparse COLMAP points when it has them, as on real data.
  const fs::path model = io::colmap_model_dir(dataset_dir);
  if (d.points_xyz.empty() && (fs::exists(model / "points3D.txt") || fs::exists(model / "points3D.bin")))
    add_points(io::read_colmap(model.string()), d);
  std::optional<Model> init;
  if (!d.points_xyz.empty()) init = model_from_points(d.points_xyz, d.points_rgb, o.sh_degree);
  Trainer t(gpu::default_context(), d, o, init ? &*init : nullptr);
  for (uint32_t i = 0; i < iters; ++i) t.step();
  ImageF im = t.render(d.test[0].cam);
  double psnr = learn::psnr(im, d.test[0].rgb);
  ImageF side(im.width() * 2, im.height(), 3);
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x)
      for (int c = 0; c < 3; ++c)
        side.at(x, y, c) = im.at(x, y, c), side.at(x + im.width(), y, c) = d.test[0].rgb.at(x, y, c);
  std::filesystem::create_directories(out_dir);
  io::write_image((std::filesystem::path(out_dir) / "demo_splat.png").string(), side);
  return psnr;
}

}  // namespace px::splat
