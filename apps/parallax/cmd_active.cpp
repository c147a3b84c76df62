// `parallax sl patterns|decode` and `parallax tof decode`: structured light
// and time-of-flight depth (docs/active.md).
#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <random>

#include "active/decode_gpu.h"
#include "active/structured_light.h"
#include "active/tof.h"
#include "calib/calib_io.h"
#include "commands.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "io/image_io.h"

namespace px::cli {
namespace {

using nlohmann::json;

ImageF read_gray(const std::string& path) {
  ImageF f = io::read_image_f(path);
  if (f.channels() == 1) return f;
  ImageF g(f.width(), f.height(), 1);
  for (int y = 0; y < f.height(); ++y)
    for (int x = 0; x < f.width(); ++x) {
      float s = 0;
      for (int c = 0; c < std::min(3, f.channels()); ++c) s += f.at(x, y, c);
      g.at(x, y) = s / std::min(3, f.channels());
    }
  return g;
}

// A [lo, hi] -> [0, 1] preview; NaN shows black.
ImageF normalised(const ImageF& im) {
  float lo = INFINITY, hi = -INFINITY;
  for (size_t i = 0; i < im.size(); ++i)
    if (std::isfinite(im.data()[i])) lo = std::min(lo, im.data()[i]), hi = std::max(hi, im.data()[i]);
  ImageF out(im.width(), im.height(), 1, 0.f);
  if (!(hi > lo)) return out;
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x)
      if (std::isfinite(im.at(x, y))) out.at(x, y) = (im.at(x, y) - lo) / (hi - lo);
  return out;
}

struct Written {
  json files = json::array();
  void add(const std::string& p) { files.push_back(p); }
};

void write_pair(Written& w, const std::string& dir, const std::string& stem, const ImageF& im) {
  io::write_exr(dir + "/" + stem + ".exr", im);
  io::write_png(dir + "/" + stem + ".png", [&] {
    const ImageF n = normalised(im);
    ImageU8 u(n.width(), n.height(), 1);
    for (int y = 0; y < n.height(); ++y)
      for (int x = 0; x < n.width(); ++x) u.at(x, y) = uint8_t(std::lround(255 * n.at(x, y)));
    return u;
  }());
  w.add(dir + "/" + stem + ".exr");
  w.add(dir + "/" + stem + ".png");
}

void finish(const Written& w, bool as_json, json extra) {
  if (as_json) {
    extra["files"] = w.files;
    std::printf("%s\n", extra.dump(2).c_str());
    return;
  }
  for (auto it = extra.begin(); it != extra.end(); ++it) std::printf("%s: %s\n", it.key().c_str(), it.value().dump().c_str());
  std::printf("wrote %zu files\n", w.files.size());
}

}  // namespace

void add_active(Families& fam) {
  auto* sl = fam.app.add_subcommand("sl", "Structured light: phase shifting with Gray-code unwrapping");
  sl->require_subcommand(1);

  auto* pat = sl->add_subcommand("patterns", "Write the projector patterns (phase images, then Gray bits)");
  auto po = std::make_shared<active::PatternOptions>();
  auto pout = std::make_shared<std::string>();
  auto pjson = std::make_shared<bool>(false);
  pat->add_option("--width", po->width, "Projector width (default 1024)");
  pat->add_option("--height", po->height, "Projector height (default 768)");
  pat->add_option("--steps", po->steps, "Phase steps N >= 3 (default 4)");
  pat->add_option("--period", po->period, "Fringe period in projector px (default 32)");
  pat->add_option("--out", *pout, "Output folder")->required();
  pat->add_flag("--json", *pjson, "Machine-readable results on stdout");
  pat->callback([=] {
    const auto ims = active::make_patterns(*po);
    std::filesystem::create_directories(*pout);
    Written w;
    for (size_t i = 0; i < ims.size(); ++i) {
      const bool phase = int(i) < po->steps;
      const std::string p = *pout + strf("/%s_%02zu.png", phase ? "phase" : "gray", phase ? i : i - po->steps);
      ImageU8 u(ims[i].width(), ims[i].height(), 1);
      for (int y = 0; y < u.height(); ++y)
        for (int x = 0; x < u.width(); ++x) u.at(x, y) = uint8_t(std::lround(255 * ims[i].at(x, y)));
      io::write_png(p, u);
      w.add(p);
    }
    finish(w, *pjson, {{"steps", po->steps}, {"gray_bits", po->gray_bits()}, {"period", po->period}});
  });

  auto* dec = sl->add_subcommand("decode", "Decode captures to wrapped/unwrapped phase, modulation, depth");
  auto dopt = std::make_shared<active::DecodeOptions>();
  auto phase_glob = std::make_shared<std::string>(), gray_glob = std::make_shared<std::string>();
  auto dout = std::make_shared<std::string>(), rig = std::make_shared<std::string>();
  auto djson = std::make_shared<bool>(false);
  dec->add_option("--phase", *phase_glob, "Phase captures glob, in step order (e.g. 'DIR/phase_*.png')")->required();
  dec->add_option("--gray", *gray_glob, "Gray-code captures glob, MSB first (omit: no unwrapping)");
  dec->add_option("--period", dopt->period, "Fringe period in projector px (default 32)");
  dec->add_option("--min-modulation", dopt->min_modulation, "Invalid below this fringe amplitude (default 0.02)");
  dec->add_option("--rig", *rig,
                  "Camera-projector calibration JSON (stereo format: left = camera, right = projector): adds depth");
  dec->add_option("--out", *dout, "Output folder")->required();
  dec->add_flag("--json", *djson, "Machine-readable results on stdout");
  dec->callback([=] {
    std::vector<ImageF> caps;
    auto phase = glob_paths(*phase_glob);
    for (const auto& p : phase) caps.push_back(read_gray(p.string()));
    active::DecodeOptions o = *dopt;
    o.steps = int(phase.size());
    o.gray_bits = 0;
    if (!gray_glob->empty()) {
      auto gray = glob_paths(*gray_glob);
      o.gray_bits = int(gray.size());
      for (const auto& p : gray) caps.push_back(read_gray(p.string()));
    }
    const active::Decoded d = active::decode_gpu(gpu::default_context(), caps, o);
    std::filesystem::create_directories(*dout);
    Written w;
    write_pair(w, *dout, "wrapped", d.wrapped);
    write_pair(w, *dout, "unwrapped", d.unwrapped);
    write_pair(w, *dout, "modulation", d.modulation);
    size_t valid = 0;
    for (size_t i = 0; i < d.unwrapped.size(); ++i) valid += std::isfinite(d.unwrapped.data()[i]);
    json info = {{"steps", o.steps}, {"gray_bits", o.gray_bits}, {"valid_pixels", valid}};
    if (!rig->empty()) {
      const calib::StereoCalib c = calib::load_stereo_calib(*rig);
      if (c.left.width != d.wrapped.width() || c.left.height != d.wrapped.height())
        fail(*rig, "left.width/height: differ from the captures' size");
      active::ProjectorCamera pc{c.left, c.right.k, c.R, c.T};
      write_pair(w, *dout, "depth", active::depth_from_phase(d.unwrapped, o.period, pc));
    }
    finish(w, *djson, info);
  });

  auto* tof = fam.app.add_subcommand("tof", "Time of flight");
  tof->require_subcommand(1);
  auto* td = tof->add_subcommand("decode", "iToF 4-phase demodulation (optionally two frequencies) to depth");
  auto q1 = std::make_shared<std::vector<std::string>>(), q2 = std::make_shared<std::vector<std::string>>();
  auto f1 = std::make_shared<double>(0), f2 = std::make_shared<double>(0);
  auto amin = std::make_shared<float>(0);
  auto tout = std::make_shared<std::string>();
  auto flying = std::make_shared<bool>(false), tjson = std::make_shared<bool>(false);
  td->add_option("--images", *q1, "The 0, 90, 180, 270 degree images")->required()->expected(4);
  td->add_option("--freq", *f1, "Modulation frequency in MHz")->required();
  td->add_option("--images2", *q2, "A second frequency's four images, for unwrapping")->expected(4);
  td->add_option("--freq2", *f2, "The second modulation frequency in MHz");
  td->add_option("--min-amplitude", *amin, "Depth is NaN below this amplitude (default 0)");
  td->add_flag("--flying", *flying, "Remove flying pixels at depth edges");
  td->add_option("--out", *tout, "Output folder")->required();
  td->add_flag("--json", *tjson, "Machine-readable results on stdout");
  td->callback([=] {
    check_option(*f1 > 0, "--freq", "must be positive (MHz)");
    auto load4 = [](const std::vector<std::string>& ps) {
      std::vector<ImageF> q;
      for (const auto& p : ps) q.push_back(read_gray(p));
      return q;
    };
    gpu::Context& ctx = gpu::default_context();
    active::ToFFrame a = active::demodulate4_gpu(ctx, load4(*q1), *f1 * 1e6);
    ImageF depth = a.depth;
    json info = {{"range_m", active::unambiguous_range(*f1 * 1e6)}};
    if (!q2->empty()) {
      check_option(*f2 > 0, "--freq2", "needed with --images2 (MHz)");
      const active::ToFFrame b = active::demodulate4_gpu(ctx, load4(*q2), *f2 * 1e6);
      active::DualFreqOptions o{*f1 * 1e6, *f2 * 1e6, 0};
      depth = active::unwrap_dual(a.depth, b.depth, o);
      const long g = std::gcd(std::lround(*f1 * 1e3), std::lround(*f2 * 1e3));
      info["range_m"] = active::unambiguous_range(g * 1e3);
    }
    if (*amin > 0) active::mask_low_amplitude(depth, a.amplitude, *amin);
    if (*flying) info["flying_removed"] = active::filter_flying_pixels(depth);
    std::filesystem::create_directories(*tout);
    Written w;
    write_pair(w, *tout, "depth", depth);
    write_pair(w, *tout, "amplitude", a.amplitude);
    write_pair(w, *tout, "phase", a.phase);
    finish(w, *tjson, info);
  });
}

}  // namespace px::cli

namespace px::cli {

// Demo stage: a camera-projector rig (projector 0.2 m to the right, turned
// back towards the scene) views a tilted plane with a bump. The generated
// patterns are projected by bilinear sampling at each pixel's exact projector
// position, with albedo, ambient light and noise (sigma 0.01); the decoded
// depth is compared with the truth.
void demo_active(const std::string& out_dir) {
  using geometry::Vec2;
  using geometry::Vec3;
  const int w = 320, h = 240;
  active::ProjectorCamera rig;
  rig.camera.width = w, rig.camera.height = h;
  rig.camera.k = {300, 300, 159.5, 119.5};
  rig.camera.d.c = {-0.05, 0.01, 0, 0, 0, 0, 0, 0};
  rig.projector = {400, 400, 255.5, 191.5};
  rig.R = geometry::rodrigues(Vec3(0.0, 0.15, 0.0));
  rig.T = Vec3(-0.2, 0.0, 0.02);
  active::PatternOptions po;
  po.width = 512, po.height = 384, po.period = 16;
  const auto patterns = active::make_patterns(po);
  ImageF truth(w, h, 1), u(w, h, 1), v(w, h, 1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Vec2 n = rig.camera.unproject(Vec2(x, y));
      const double z = 1.0 + 0.3 * n.x() + 0.15 * std::exp(-(n.x() * n.x() + n.y() * n.y()) / 0.03);
      const Vec3 p = rig.R * Vec3(n.x() * z, n.y() * z, z) + rig.T;
      truth.at(x, y) = float(z);
      u.at(x, y) = float(rig.projector.fx * p.x() / p.z() + rig.projector.cx);
      v.at(x, y) = float(rig.projector.fy * p.y() / p.z() + rig.projector.cy);
    }
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0, 0.01f);
  std::vector<ImageF> caps;
  for (const ImageF& pat : patterns) {
    ImageF c(w, h, 1);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const float px = std::clamp(u.at(x, y), 0.f, po.width - 1.001f), py = std::clamp(v.at(x, y), 0.f, po.height - 1.001f);
        const int x0 = int(px), y0 = int(py);
        const float fx = px - x0, fy = py - y0;
        const float s = (1 - fy) * ((1 - fx) * pat.at(x0, y0) + fx * pat.at(x0 + 1, y0)) +
                        fy * ((1 - fx) * pat.at(x0, y0 + 1) + fx * pat.at(x0 + 1, y0 + 1));
        const float albedo = 0.6f + 0.3f * std::sin(0.04f * x) * std::cos(0.05f * y);
        c.at(x, y) = 0.05f + albedo * s + noise(rng);
      }
    caps.push_back(std::move(c));
  }
  const active::Decoded d = active::decode_gpu(gpu::default_context(), caps, {po.steps, po.period, po.gray_bits(), 0.05f});
  const ImageF depth = active::depth_from_phase(d.unwrapped, po.period, rig);
  ImageF err(w, h, 1);
  double e2 = 0, worst = 0;
  int n = 0, jumps = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const double e = depth.at(x, y) - truth.at(x, y);
      err.at(x, y) = float(std::abs(e));
      if (!std::isfinite(e)) continue;
      e2 += e * e, worst = std::max(worst, std::abs(e)), ++n;
      jumps += std::abs(active::phase_to_column(d.unwrapped.at(x, y), po.period) - u.at(x, y)) > po.period / 2;
    }
  const std::string dir = out_dir + "/active";
  std::filesystem::create_directories(dir);
  Written wr;
  write_pair(wr, dir, "wrapped", d.wrapped);
  write_pair(wr, dir, "unwrapped", d.unwrapped);
  write_pair(wr, dir, "modulation", d.modulation);
  write_pair(wr, dir, "depth", depth);
  write_pair(wr, dir, "depth_error", err);
  for (int k : {0, po.steps + 2}) {
    ImageF c = caps[k];
    for (size_t i = 0; i < c.size(); ++i) c.data()[i] = std::clamp(c.data()[i], 0.f, 1.f);
    io::write_image(dir + strf("/capture_%02d.png", k), c);
  }
  std::printf("[active]  phase shift N=%d + %d Gray bits, %dx%d: depth RMS %.2f mm, max %.2f mm, %d of %d pixels "
              "with a 2pi error\n",
              po.steps, po.gray_bits(), w, h, 1e3 * std::sqrt(e2 / std::max(n, 1)), 1e3 * worst, jumps, n);
}

}  // namespace px::cli
