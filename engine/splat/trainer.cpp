#include "splat/trainer.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <filesystem>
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

// ---------------------------------------------------------------- data

ImageF resize(const ImageF& im, int w, int h) {
  if (w == im.width() && h == im.height()) return im;
  ImageF out(w, h, im.channels());
  double sx = double(im.width()) / w, sy = double(im.height()) / h;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      // Area filter over the source footprint (exact for integer factors).
      double x0 = x * sx, x1 = (x + 1) * sx, y0 = y * sy, y1 = (y + 1) * sy;
      for (int c = 0; c < im.channels(); ++c) {
        double acc = 0, wsum = 0;
        for (int yy = int(y0); yy < std::min(im.height(), int(std::ceil(y1))); ++yy)
          for (int xx = int(x0); xx < std::min(im.width(), int(std::ceil(x1))); ++xx) {
            double wx = std::min<double>(xx + 1, x1) - std::max<double>(xx, x0);
            double wy = std::min<double>(yy + 1, y1) - std::max<double>(yy, y0);
            double wt = std::max(0.0, wx) * std::max(0.0, wy);
            acc += wt * im.at(xx, yy, c);
            wsum += wt;
          }
        out.at(x, y, c) = float(wsum > 0 ? acc / wsum : 0);
      }
    }
  return out;
}

namespace {
namespace fs = std::filesystem;

// The image of a view: NAME, NAME.png or NAME.jpg under the first root that has it.
fs::path find_image(const std::vector<fs::path>& roots, const std::string& name, const std::string& where) {
  for (const auto& r : roots)
    for (const char* ext : {"", ".png", ".jpg"})
      if (fs::is_regular_file(r / (name + ext))) return r / (name + ext);
  fail(where, "image '" + name + "' not found");
}

// Resamples a distorted image onto the pinhole camera with the same fx, fy,
// cx, cy (bilinear); pixels whose source falls outside get alpha 0, so they
// composite to the background.
ImageF undistort(const ImageF& im, const io::Intrinsics& k) {
  const auto d = geometry::Distortion::opencv(k.dist.k1, k.dist.k2, k.dist.p1, k.dist.p2, k.dist.k3);
  int W = im.width(), H = im.height(), C = im.channels();
  ImageF out(W, H, 4);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      // Pixel centres at integer + 0.5 (io/cameras.h).
      geometry::Vec2 xd = d.distort({(x + 0.5 - k.cx) / k.fx, (y + 0.5 - k.cy) / k.fy});
      double u = xd.x() * k.fx + k.cx - 0.5, v = xd.y() * k.fy + k.cy - 0.5;
      if (!(u >= -0.5 && v >= -0.5 && u <= W - 0.5 && v <= H - 0.5)) continue;  // out stays 0 (alpha 0)
      u = std::clamp(u, 0.0, W - 1.0), v = std::clamp(v, 0.0, H - 1.0);
      int x0 = std::min(int(u), std::max(W - 2, 0)), y0 = std::min(int(v), std::max(H - 2, 0));
      int x1 = std::min(x0 + 1, W - 1), y1 = std::min(y0 + 1, H - 1);
      double fu = u - x0, fv = v - y0;
      auto sample = [&](int c) {
        auto at = [&](int xx, int yy) { return double(im.at(xx, yy, std::min(c, C - 1))); };
        return float((1 - fv) * ((1 - fu) * at(x0, y0) + fu * at(x1, y0)) + fv * ((1 - fu) * at(x0, y1) + fu * at(x1, y1)));
      };
      for (int c = 0; c < 3; ++c) out.at(x, y, c) = sample(c);
      out.at(x, y, 3) = C == 4 ? sample(3) : 1.f;
    }
  return out;
}

// A splat camera from a shared-loader view: OpenCV c2w, intrinsics scaled to w x h.
Camera to_camera(const io::CameraView& v, const io::Intrinsics& k, int w, int h) {
  Eigen::Matrix4d gl = io::opencv_to_opengl(v.c2w);
  float m[16];
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) m[r * 4 + c] = float(gl(r, c));
  double sx = double(w) / k.width, sy = double(h) / k.height;
  return Camera::from_c2w_opengl(m, float(k.fx * sx), float(k.fy * sy), float(k.cx * sx), float(k.cy * sy), w, h);
}

// Loads, undistorts, composites over `bg` and resizes one view's image.
View load_view(const io::CameraSet& set, const io::CameraView& cv, const std::vector<fs::path>& roots,
               const std::string& where, float scale, const std::array<float, 3>& bg) {
  ImageF im = io::read_image_f(find_image(roots, cv.name, where).string());
  io::Intrinsics k = set.of(cv);
  int W = im.width(), H = im.height();
  if (W != k.width || H != k.height) {
    // The file's w/h describe another resolution of the same image.
    double sx = double(W) / k.width, sy = double(H) / k.height;
    k.fx *= sx, k.cx *= sx, k.fy *= sy, k.cy *= sy;
    k.width = W, k.height = H;
  }
  if (k.dist.any()) im = undistort(im, k);
  int w = std::max(1, int(std::lround(W * scale))), h = std::max(1, int(std::lround(H * scale)));
  View v;
  v.name = fs::path(cv.name).filename().string();
  v.cam = to_camera(cv, k, w, h);
  ImageF rgb(W, H, 3);
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      float a = im.channels() == 4 ? im.at(x, y, 3) : 1.f;
      for (int c = 0; c < 3; ++c) {
        float col = im.at(x, y, std::min(c, im.channels() - 1));
        rgb.at(x, y, c) = col * a + bg[c] * (1 - a);
      }
    }
  v.rgb = resize(rgb, w, h);
  return v;
}

std::vector<View> load_split(const fs::path& dir, const std::string& file, float scale, const std::array<float, 3>& bg) {
  std::string path = (dir / file).string();
  io::CameraSet set = io::read_transforms_json(path);
  std::vector<View> views;
  for (size_t i = 0; i < set.views.size(); ++i)
    views.push_back(load_view(set, set.views[i], {dir}, strf("%s: frames[%zu].file_path", path.c_str(), i), scale, bg));
  return views;
}

Dataset start(float scale, bool white_bg) {
  if (!(scale > 0 && scale <= 1)) throw Error("invalid option --scale: must be in (0, 1]");
  Dataset d;
  d.background = white_bg ? std::array<float, 3>{1, 1, 1} : std::array<float, 3>{0, 0, 0};
  return d;
}

void add_points(const io::CameraSet& set, Dataset& d) {
  for (const auto& p : set.points)
    for (int k = 0; k < 3; ++k) {
      d.points_xyz.push_back(float(p.xyz[k]));
      d.points_rgb.push_back(p.rgb[k] / 255.f);
    }
}

void set_extent(Dataset& d) {
  std::array<double, 3> c = {0, 0, 0};
  for (auto& v : d.train) {
    auto e = v.cam.center();
    for (int a = 0; a < 3; ++a) c[a] += e[a] / d.train.size();
  }
  double r = 0;
  for (auto& v : d.train) {
    auto e = v.cam.center();
    r = std::max(r, std::sqrt((e[0] - c[0]) * (e[0] - c[0]) + (e[1] - c[1]) * (e[1] - c[1]) + (e[2] - c[2]) * (e[2] - c[2])));
  }
  d.extent = float(1.1 * std::max(r, 1e-3));
}
}  // namespace

std::vector<View> load_cameras(const std::string& json_path, int width, int height) {
  io::CameraSet set = io::read_transforms_json(json_path);
  std::vector<View> out;
  for (const auto& cv : set.views) {
    const io::Intrinsics& k = set.of(cv);
    View v;
    v.name = fs::path(cv.name).filename().string();
    // Pinhole even when the file has distortion: training undistorts to the same fx, fy, cx, cy.
    v.cam = to_camera(cv, k, width > 0 ? width : k.width, height > 0 ? height : k.height);
    out.push_back(std::move(v));
  }
  return out;
}

Dataset load_transforms(const std::string& dir, float scale, bool white_bg, bool load_test) {
  Dataset d = start(scale, white_bg);
  fs::path p(dir);
  if (!fs::exists(p / "transforms_train.json")) fail(dir, "transforms_train.json: missing");
  d.train = load_split(p, "transforms_train.json", scale, d.background);
  if (load_test) {
    if (fs::exists(p / "transforms_val.json")) d.test = load_split(p, "transforms_val.json", scale, d.background);
    else if (fs::exists(p / "transforms_test.json"))
      d.test = load_split(p, "transforms_test.json", scale, d.background);
  }
  set_extent(d);
  return d;
}

Dataset load_colmap(const std::string& dir, float scale, bool white_bg, bool load_test) {
  Dataset d = start(scale, white_bg);
  std::string model = io::colmap_model_dir(dir);
  io::CameraSet set = io::read_colmap(model);
  if (set.views.empty()) fail(model, "images: no images in the model");
  // The reference's --eval: sorted by name, every 8th (from the first) is test.
  std::vector<io::CameraView> views = set.views;
  std::sort(views.begin(), views.end(), [](auto& a, auto& b) { return a.name < b.name; });
  std::vector<fs::path> roots = {fs::path(dir) / "images", fs::path(dir)};
  for (size_t i = 0; i < views.size(); ++i) {
    View v = load_view(set, views[i], roots, strf("%s: images: %s", model.c_str(), views[i].name.c_str()), scale,
                       d.background);
    (load_test && i % 8 == 0 ? d.test : d.train).push_back(std::move(v));
  }
  if (d.train.empty()) fail(model, "images: too few images for a train split");
  add_points(set, d);
  set_extent(d);
  return d;
}

Dataset load_dataset(const std::string& dir, float scale, bool white_bg, bool load_test) {
  if (fs::exists(fs::path(dir) / "transforms_train.json")) return load_transforms(dir, scale, white_bg, load_test);
  if (fs::is_directory(fs::path(dir) / "sparse")) return load_colmap(dir, scale, white_bg, load_test);
  fail(dir, "transforms_train.json: missing (and no COLMAP sparse/0 or sparse)");
}

// ---------------------------------------------------------------- training

void TrainOptions::check() const {
  check_option(iters >= 1, "--iters", "must be >= 1");
  check_option(sh_degree <= 3, "--sh-degree", "must be 0..3");
  check_option(init_points >= 1, "--init-points", "must be >= 1");
  check_option(max_gaussians == 0 || max_gaussians >= init_points, "--max-gaussians", "must be 0 or >= the initial count");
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
  float lr_pos = float(std::exp(std::log(opt_.lr_pos) * (1 - tfrac) + std::log(opt_.lr_pos_final) * tfrac)) * data_.extent;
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
  } else if (it_ >= opt_.densify_from && it_ <= opt_.densify_until && it_ % opt_.densify_every == 0) densify();
  else if (opt_.opacity_reset_every && it_ % opt_.opacity_reset_every == 0 && it_ <= opt_.densify_until) densify();
  st.gaussians = r_.size();
  return st;
}

void Trainer::densify() {
  Model p = r_.download_model();
  const size_t N = p.size();
  Model mm = p, vv = p;  // moments in the same layout
  mm.unflatten(adam_.first_moment().download<float>(p.param_floats()));
  vv.unflatten(adam_.second_moment().download<float>(p.param_floats()));
  auto dens = r_.densify().download<float>(N * 2);
  const bool grow = it_ >= opt_.densify_from && it_ <= opt_.densify_until && it_ % opt_.densify_every == 0;
  const bool reset = opt_.opacity_reset_every && it_ % opt_.opacity_reset_every == 0;
  const float ext = data_.extent;
  auto sig = [](float x) { return 1.f / (1.f + std::exp(-x)); };

  std::vector<uint8_t> clone(N, 0), split(N, 0), keep(N, 1);
  std::vector<std::pair<float, uint32_t>> cand;
  if (grow) {
    for (size_t i = 0; i < N; ++i) {
      float g = dens[2 * i + 1] > 0 ? dens[2 * i] / dens[2 * i + 1] : 0.f;
      if (g >= opt_.densify_grad) cand.push_back({g, uint32_t(i)});
    }
    if (opt_.max_gaussians) {  // budget: the largest gradients first, new ones never past the cap
      std::sort(cand.begin(), cand.end(), std::greater<>());
      size_t room = opt_.max_gaussians > N ? opt_.max_gaussians - N : 0;
      if (cand.size() > room) cand.resize(room);
    }
    for (auto& [g, i] : cand) {
      float smax = std::exp(std::max({p.scales[i * 3], p.scales[i * 3 + 1], p.scales[i * 3 + 2]}));
      (smax <= opt_.percent_dense * ext ? clone : split)[i] = 1;
    }
    for (size_t i = 0; i < N; ++i) {
      float smax = std::exp(std::max({p.scales[i * 3], p.scales[i * 3 + 1], p.scales[i * 3 + 2]}));
      if (sig(p.opacities[i]) < opt_.prune_opacity) keep[i] = 0;
      if (it_ > opt_.opacity_reset_every && smax > 0.1f * ext) keep[i] = 0;
    }
  }
  Model np, nm, nv;
  np.sh_degree = nm.sh_degree = nv.sh_degree = p.sh_degree;
  Model zero;
  zero.sh_degree = p.sh_degree;
  zero.resize(1);
  std::fill(zero.quats.begin(), zero.quats.end(), 0.f);
  std::normal_distribution<float> nd(0.f, 1.f);
  for (size_t i = 0; i < N; ++i) {
    if (split[i]) {
      // Two samples from the Gaussian, scales / 1.6; the original goes.
      float w = p.quats[i * 4], x = p.quats[i * 4 + 1], y = p.quats[i * 4 + 2], z = p.quats[i * 4 + 3];
      float qn = std::sqrt(w * w + x * x + y * y + z * z);
      w /= qn, x /= qn, y /= qn, z /= qn;
      float R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
      for (int k = 0; k < 2; ++k) {
        float s[3];
        for (int a = 0; a < 3; ++a) s[a] = nd(rng_) * std::exp(p.scales[i * 3 + a]);
        np.push_from(p, i);
        size_t j = np.size() - 1;
        for (int a = 0; a < 3; ++a) {
          np.means[j * 3 + a] += R[a * 3] * s[0] + R[a * 3 + 1] * s[1] + R[a * 3 + 2] * s[2];
          np.scales[j * 3 + a] -= std::log(1.6f);
        }
        nm.push_from(zero, 0);
        nv.push_from(zero, 0);
      }
      continue;
    }
    if (!keep[i]) continue;
    np.push_from(p, i), nm.push_from(mm, i), nv.push_from(vv, i);
    if (clone[i]) np.push_from(p, i), nm.push_from(zero, 0), nv.push_from(zero, 0);
  }
  if (reset) {
    const float cap = std::log(0.01f / 0.99f);
    for (size_t i = 0; i < np.size(); ++i) {
      if (np.opacities[i] > cap) {
        np.opacities[i] = cap;
        nm.opacities[i] = nv.opacities[i] = 0.f;
      }
    }
  }
  r_.set_model(np);  // also clears the densification statistics
  adam_.reset(np.param_floats(), nm.flatten(), nv.flatten());
  log::debug("splat densify at %u: %zu -> %zu Gaussians", it_, N, np.size());
}

// MCMC relocation (3DGS-MCMC, eq. 9): n Gaussians sharing one source's
// place keep its rendered contribution with opacity 1 - (1 - o)^(1/n) and
// scales times o / sum_{i=1..n} sum_{k<i} C(i-1, k) (-1)^k o'^(k+1) / sqrt(k+1).
namespace {
constexpr int kMaxShare = 51;
void share(float& logit, float* log_scale, int n) {
  n = std::min(n, kMaxShare);
  double o = 1 / (1 + std::exp(-double(logit)));
  double on = std::clamp(1 - std::pow(1 - o, 1.0 / n), 0.005, 1 - 1e-7);
  double sum = 0;
  for (int i = 1; i <= n; ++i) {
    double c = 1;  // C(i-1, k)
    for (int k = 0; k < i; ++k) {
      sum += c * ((k & 1) ? -1 : 1) * std::pow(on, k + 1) / std::sqrt(k + 1.0);
      c = c * (i - 1 - k) / (k + 1);
    }
  }
  logit = float(std::log(on / (1 - on)));
  double f = o / sum;
  for (int a = 0; a < 3; ++a) log_scale[a] += float(std::log(std::max(f, 1e-12)));
}
}  // namespace

void Trainer::relocate() {
  Model p = r_.download_model();
  const size_t N = p.size();
  Model mm = p, vv = p;
  mm.unflatten(adam_.first_moment().download<float>(p.param_floats()));
  vv.unflatten(adam_.second_moment().download<float>(p.param_floats()));
  auto sig = [](float x) { return 1.f / (1.f + std::exp(-x)); };
  std::vector<size_t> dead;
  std::vector<double> w_alive(N);
  for (size_t i = 0; i < N; ++i) {
    double o = sig(p.opacities[i]);
    bool d = o <= opt_.prune_opacity;
    if (d) dead.push_back(i);
    w_alive[i] = d ? 0 : o;
  }
  const size_t target = std::max(N, std::min<size_t>(opt_.max_gaussians, size_t(opt_.mcmc_grow * double(N))));
  const size_t add = target - N;
  if (dead.size() == N || (dead.empty() && add == 0)) return;
  Model zero;
  zero.sh_degree = p.sh_degree;
  zero.resize(1);
  std::fill(zero.quats.begin(), zero.quats.end(), 0.f);
  auto reset_moments = [&](size_t i) { mm.copy_from(zero, 0, i), vv.copy_from(zero, 0, i); };
  // Sources drawn by opacity (with replacement); each source's copies share it.
  auto place = [&](const std::vector<double>& w, size_t count, auto&& put) {
    std::discrete_distribution<size_t> pick(w.begin(), w.end());
    std::vector<size_t> src(count);
    std::vector<int> uses(N, 1);
    for (auto& s : src) ++uses[s = pick(rng_)];
    for (size_t i = 0; i < N; ++i)
      if (uses[i] > 1) {
        share(p.opacities[i], &p.scales[i * 3], uses[i]);
        reset_moments(i);
      }
    for (size_t k = 0; k < count; ++k) put(k, src[k]);
  };
  if (!dead.empty())
    place(w_alive, dead.size(), [&](size_t k, size_t s) {
      p.copy_from(p, s, dead[k]);
      reset_moments(dead[k]);
    });
  if (add > 0) {  // growth: sources drawn from all Gaussians, after the moves
    std::vector<double> w_all(N);
    for (size_t i = 0; i < N; ++i) w_all[i] = sig(p.opacities[i]);
    std::vector<size_t> news;
    place(w_all, add, [&](size_t, size_t s) { news.push_back(s); });
    const Model src = p;  // push_from must not read the vectors it grows
    for (size_t s : news) p.push_from(src, s), mm.push_from(zero, 0), vv.push_from(zero, 0);
  }
  r_.set_model(p);
  adam_.reset(p.param_floats(), mm.flatten(), vv.flatten());
  log::debug("splat mcmc at %u: %zu dead moved, %zu -> %zu Gaussians", it_, dead.size(), N, p.size());
}

namespace {
constexpr char kStateMagic[8] = {'P', 'X', 'A', 'D', 'A', 'M', '0', '2'};
constexpr char kStateMagicV1[8] = {'P', 'X', 'A', 'D', 'A', 'M', '0', '1'};
}  // namespace

// docs/formats.md, "Splat optimizer state": v2 adds the densification
// statistics and the schedule (iteration, view order, RNG) after the moments.
void Trainer::save_optimizer(const std::string& path) const {
  const uint64_t n = adam_.size(), t = adam_.steps(), nd = 2 * r_.size();
  auto m = adam_.first_moment().download<float>(n);
  auto v = adam_.second_moment().download<float>(n);
  auto dens = r_.densify().download<float>(nd);
  std::ostringstream rng;
  rng << rng_;
  const std::string rs = rng.str();
  const uint32_t head[4] = {it_, uint32_t(order_pos_), uint32_t(order_.size()), uint32_t(rs.size())};
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    auto put = [&](const void* p, size_t bytes) { f.write(static_cast<const char*>(p), std::streamsize(bytes)); };
    put(kStateMagic, 8);
    put(&n, 8);
    put(&t, 8);
    put(m.data(), n * 4);
    put(v.data(), n * 4);
    put(&nd, 8);
    put(dens.data(), nd * 4);
    put(head, sizeof head);
    put(order_.data(), order_.size() * 4);
    put(rs.data(), rs.size());
    if (!f) fail(path, "write failed");
  });
}

void Trainer::load_optimizer(const std::string& path) {
  const std::vector<uint8_t> b = read_file(path);
  const bool v1 = b.size() >= 8 && std::memcmp(b.data(), kStateMagicV1, 8) == 0;
  if (b.size() < 24 || (!v1 && std::memcmp(b.data(), kStateMagic, 8) != 0))
    fail(path, "magic: not a Parallax splat optimizer state (PXADAM02 or PXADAM01)");
  uint64_t n, t;
  std::memcpy(&n, b.data() + 8, 8);
  std::memcpy(&t, b.data() + 16, 8);
  if (n != adam_.size())
    fail(path, strf("n: %llu parameters, the model has %llu (another model's state?)", (unsigned long long)n,
                    (unsigned long long)adam_.size()));
  const uint64_t moments_end = 24 + 8 * n;
  if (b.size() < moments_end || (v1 && b.size() != moments_end))
    fail(path, strf("size: %zu bytes, the moments alone need %llu", b.size(), (unsigned long long)moments_end));
  size_t at = moments_end;
  auto take = [&](void* dst, size_t bytes, const char* field) {
    if (b.size() - at < bytes) fail(path, strf("%s: the file is truncated", field));
    std::memcpy(dst, b.data() + at, bytes);
    at += bytes;
  };
  std::vector<float> dens;
  uint32_t head[4] = {0, 0, 0, 0};
  std::vector<uint32_t> order;
  std::string rs;
  if (!v1) {
    uint64_t nd;
    take(&nd, 8, "densify_count");
    if (nd != 2 * r_.size())
      fail(path, strf("densify_count: %llu, expected %zu (2 per Gaussian)", (unsigned long long)nd, 2 * r_.size()));
    dens.resize(nd);
    take(dens.data(), nd * 4, "densify");
    take(head, sizeof head, "schedule");
    if (head[2] != data_.train.size())
      fail(path, strf("views: %u training views, this dataset has %zu", head[2], data_.train.size()));
    if (head[2] && head[1] >= head[2]) fail(path, strf("order_pos: %u is past the %u views", head[1], head[2]));
    order.resize(head[2]);
    take(order.data(), order.size() * 4, "order");
    for (uint32_t k : order)
      if (k >= head[2]) fail(path, strf("order: view %u is past the %u views", k, head[2]));
    rs.resize(head[3]);
    take(rs.data(), rs.size(), "rng");
    if (at != b.size()) fail(path, strf("size: %zu bytes, %zu expected", b.size(), at));
  }
  std::vector<float> m(n), v(n);
  std::memcpy(m.data(), b.data() + 24, n * 4);
  std::memcpy(v.data(), b.data() + 24 + 4 * n, n * 4);
  if (!v1) {
    std::mt19937 rng;
    std::istringstream in(rs);
    in >> rng;
    if (!in) fail(path, "rng: not a std::mt19937 state");
    r_.densify().upload(dens);
    order_ = std::move(order);
    order_pos_ = head[1];
    rng_ = rng;
    set_iteration(head[0]);
  }
  adam_.reset(n, m, v);
  adam_.set_steps(t);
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
      for (int c = 0; c < 3; ++c) side.at(x, y, c) = im.at(x, y, c), side.at(x + im.width(), y, c) = d.test[0].rgb.at(x, y, c);
  std::filesystem::create_directories(out_dir);
  io::write_image((std::filesystem::path(out_dir) / "demo_splat.png").string(), side);
  return psnr;
}

}  // namespace px::splat
