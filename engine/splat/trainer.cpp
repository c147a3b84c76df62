#include "splat/trainer.h"

#include <optional>

#include "io/cameras.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <filesystem>
#include <numeric>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "gpu/context.h"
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
std::vector<View> load_split(const std::filesystem::path& dir, const std::string& file, float scale,
                             const std::array<float, 3>& bg) {
  auto path = dir / file;
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_text(path));
  } catch (const nlohmann::json::exception& e) {
    fail(path.string(), std::string("not valid JSON: ") + e.what());
  }
  if (!j.contains("frames") || !j["frames"].is_array()) fail(path.string(), "frames: missing or not an array");
  std::vector<View> views;
  for (size_t i = 0; i < j["frames"].size(); ++i) {
    const auto& f = j["frames"][i];
    std::string where = path.string() + ": frames[" + std::to_string(i) + "]";
    if (!f.contains("file_path")) fail(where, "file_path: missing");
    if (!f.contains("transform_matrix") || f["transform_matrix"].size() != 4) fail(where, "transform_matrix: missing or not 4x4");
    std::string fp = f["file_path"].get<std::string>();
    std::filesystem::path img = dir / fp;
    if (!std::filesystem::exists(img)) img = dir / (fp + ".png");
    if (!std::filesystem::exists(img)) fail(where, "file_path: image '" + fp + "' not found");
    ImageF im = io::read_image_f(img.string());
    float m[16];
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m[r * 4 + c] = f["transform_matrix"][r][c].get<float>();
    int W = im.width(), H = im.height();
    float fx, fy, cx = W * 0.5f, cy = H * 0.5f;
    if (j.contains("fl_x")) {
      fx = j["fl_x"].get<float>();
      fy = j.contains("fl_y") ? j["fl_y"].get<float>() : fx;
      if (j.contains("cx")) cx = j["cx"].get<float>();
      if (j.contains("cy")) cy = j["cy"].get<float>();
    } else if (j.contains("camera_angle_x")) {
      fx = fy = 0.5f * W / std::tan(0.5f * j["camera_angle_x"].get<float>());
    } else fail(path.string(), "camera_angle_x or fl_x: missing");
    int w = std::max(1, int(std::lround(W * scale))), h = std::max(1, int(std::lround(H * scale)));
    float sx = float(w) / W, sy = float(h) / H;
    View v;
    v.name = std::filesystem::path(fp).filename().string();
    v.cam = Camera::from_c2w_opengl(m, fx * sx, fy * sy, cx * sx, cy * sy, w, h);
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
    views.push_back(std::move(v));
  }
  return views;
}
}  // namespace

std::vector<View> load_cameras(const std::string& json_path, int width, int height) {
  std::filesystem::path path(json_path);
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(read_text(path));
  } catch (const nlohmann::json::exception& e) {
    fail(path.string(), std::string("not valid JSON: ") + e.what());
  }
  if (!j.contains("frames") || !j["frames"].is_array()) fail(path.string(), "frames: missing or not an array");
  int W = j.value("w", 0), H = j.value("h", 0);
  std::vector<View> out;
  for (size_t i = 0; i < j["frames"].size(); ++i) {
    const auto& f = j["frames"][i];
    std::string where = path.string() + ": frames[" + std::to_string(i) + "]";
    if (!f.contains("transform_matrix") || f["transform_matrix"].size() != 4) fail(where, "transform_matrix: missing or not 4x4");
    std::string fp = f.value("file_path", "view_" + std::to_string(i));
    if (W <= 0 || H <= 0) {
      auto dir = path.parent_path();
      std::filesystem::path img = dir / fp;
      if (!std::filesystem::exists(img)) img = dir / (fp + ".png");
      if (!std::filesystem::exists(img)) fail(where, "w/h missing and image '" + fp + "' not found: pass --width/--height");
      ImageU8 im = io::read_image_u8(img.string());
      W = im.width(), H = im.height();
    }
    float m[16];
    for (int r = 0; r < 4; ++r)
      for (int c = 0; c < 4; ++c) m[r * 4 + c] = f["transform_matrix"][r][c].get<float>();
    float fx, fy, cx = W * 0.5f, cy = H * 0.5f;
    if (j.contains("fl_x")) {
      fx = j["fl_x"].get<float>();
      fy = j.contains("fl_y") ? j["fl_y"].get<float>() : fx;
      cx = j.value("cx", cx), cy = j.value("cy", cy);
    } else if (j.contains("camera_angle_x")) fx = fy = 0.5f * W / std::tan(0.5f * j["camera_angle_x"].get<float>());
    else fail(path.string(), "camera_angle_x or fl_x: missing");
    int w = width > 0 ? width : W, h = height > 0 ? height : H;
    float sx = float(w) / W, sy = float(h) / H;
    View v;
    v.name = std::filesystem::path(fp).filename().string();
    v.cam = Camera::from_c2w_opengl(m, fx * sx, fy * sy, cx * sx, cy * sy, w, h);
    out.push_back(std::move(v));
  }
  return out;
}

Dataset load_transforms(const std::string& dir, float scale, bool white_bg, bool load_test) {
  if (!(scale > 0 && scale <= 1)) throw Error("invalid option --scale: must be in (0, 1]");
  Dataset d;
  d.background = white_bg ? std::array<float, 3>{1, 1, 1} : std::array<float, 3>{0, 0, 0};
  std::filesystem::path p(dir);
  if (!std::filesystem::exists(p / "transforms_train.json")) fail(dir, "transforms_train.json: missing");
  d.train = load_split(p, "transforms_train.json", scale, d.background);
  if (load_test) {
    if (std::filesystem::exists(p / "transforms_val.json")) d.test = load_split(p, "transforms_val.json", scale, d.background);
    else if (std::filesystem::exists(p / "transforms_test.json"))
      d.test = load_split(p, "transforms_test.json", scale, d.background);
  }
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
  return d;
}

// ---------------------------------------------------------------- training

void TrainOptions::check() const {
  check_option(iters >= 1, "--iters", "must be >= 1");
  check_option(sh_degree <= 3, "--sh-degree", "must be 0..3");
  check_option(init_points >= 1, "--init-points", "must be >= 1");
  check_option(max_gaussians == 0 || max_gaussians >= init_points, "--max-gaussians", "must be 0 or >= the initial count");
  check_option(densify_every >= 1, "densify_every", "must be >= 1");
  check_option(ssim_weight >= 0 && ssim_weight <= 1, "--ssim-weight", "must be in [0, 1]");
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
  r_.record_backward(s);

  // One Adam dispatch over all groups (learn::Adam segments); position lr
  // decays log-linearly (the reference's schedule).
  const uint64_t N = r_.size();
  const uint32_t K = sh_coeffs(r_.sh_degree());
  double tfrac = std::min(1.0, double(it_) / double(std::max(1u, opt_.iters)));
  float lr_pos = float(std::exp(std::log(opt_.lr_pos) * (1 - tfrac) + std::log(opt_.lr_pos_final) * tfrac)) * data_.extent;
  const uint64_t n = N * (11 + 3 * K);
  const learn::AdamSegment segs[] = {{3 * N, lr_pos},
                                     {6 * N, opt_.lr_scale},
                                     {10 * N, opt_.lr_rot},
                                     {11 * N, opt_.lr_opacity},
                                     {n, opt_.lr_rest, 3 * K, 3, opt_.lr_dc}};  // per Gaussian: DC, then the rest
  if (N > 0) {
    s.stage("adam");
    adam_.step_segments(s, r_.params(), r_.grads(), segs, false);
  }
  s.submit_and_wait();

  StepStats st;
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

  if (it_ >= opt_.densify_from && it_ <= opt_.densify_until && it_ % opt_.densify_every == 0) densify();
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

namespace {
constexpr char kAdamMagic[8] = {'P', 'X', 'A', 'D', 'A', 'M', '0', '1'};
}

void Trainer::save_optimizer(const std::string& path) const {
  const uint64_t n = adam_.size(), t = adam_.steps();
  auto m = adam_.first_moment().download<float>(n);
  auto v = adam_.second_moment().download<float>(n);
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(kAdamMagic, 8);
    f.write(reinterpret_cast<const char*>(&n), 8);
    f.write(reinterpret_cast<const char*>(&t), 8);
    f.write(reinterpret_cast<const char*>(m.data()), std::streamsize(n * 4));
    f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(n * 4));
    if (!f) fail(path, "write failed");
  });
}

void Trainer::load_optimizer(const std::string& path) {
  const std::vector<uint8_t> b = read_file(path);
  if (b.size() < 24 || std::memcmp(b.data(), kAdamMagic, 8) != 0) fail(path, "magic: not a Parallax Adam state (PXADAM01)");
  uint64_t n, t;
  std::memcpy(&n, b.data() + 8, 8);
  std::memcpy(&t, b.data() + 16, 8);
  if (n != adam_.size())
    fail(path, strf("n: %llu parameters, the model has %llu (another model's state?)", (unsigned long long)n,
                    (unsigned long long)adam_.size()));
  if (b.size() != 24 + 8 * n) fail(path, strf("size: %zu bytes, expected %llu", b.size(), (unsigned long long)(24 + 8 * n)));
  std::vector<float> m(n), v(n);
  std::memcpy(m.data(), b.data() + 24, n * 4);
  std::memcpy(v.data(), b.data() + 24 + 4 * n, n * 4);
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
  Dataset d = load_transforms(dataset_dir, 0.5f, true);
  if (d.test.empty()) fail(dataset_dir, "no val/test split for the held-out view");
  d.test.resize(1);
  TrainOptions o;
  o.iters = iters;
  o.init_points = 10000;
  o.densify_every = 100;
  o.densify_from = std::min(o.densify_from, iters / 2);
  // Start from the dataset's sparse COLMAP points when it has them, as on real data.
  std::optional<Model> init;
  const auto sparse = std::filesystem::path(dataset_dir) / "sparse" / "0";
  if (std::filesystem::exists(sparse / "points3D.txt")) {
    io::CameraSet cs = io::read_colmap_text(sparse.string());
    std::vector<float> xyz, rgb;
    for (const auto& p : cs.points)
      for (int k = 0; k < 3; ++k) {
        xyz.push_back(float(p.xyz[k]));
        rgb.push_back(p.rgb[k] / 255.f);
      }
    if (!cs.points.empty()) init = model_from_points(xyz, rgb, o.sh_degree);
  }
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
