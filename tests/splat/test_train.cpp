#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "core/fs.h"
#include "core/timer.h"
#include "gpu/context.h"
#include "learn/metrics.h"
#include "scenes.h"
#include "splat/trainer.h"
#include "test_util.h"

using namespace px;
using namespace px::splat;

namespace {
// A ground-truth scene of coloured blobs, seen from a ring of cameras.
Dataset synthetic_dataset(gpu::Context& ctx, int views, int size) {
  Model gt;
  gt.sh_degree = 0;
  std::mt19937 rng(3);
  auto U = [&](float a, float b) { return std::uniform_real_distribution<float>(a, b)(rng); };
  gt.resize(40);
  for (size_t i = 0; i < gt.size(); ++i) {
    for (int a = 0; a < 3; ++a) gt.means[i * 3 + a] = U(-0.5f, 0.5f), gt.scales[i * 3 + a] = U(-2.6f, -1.8f);
    for (int a = 0; a < 4; ++a) gt.quats[i * 4 + a] = U(-1, 1);
    gt.opacities[i] = U(0.5f, 3.f);
    for (int c = 0; c < 3; ++c) gt.sh[i * 3 + c] = U(-1.5f, 1.5f);
  }
  Renderer r(ctx);
  r.set_model(gt);
  Dataset d;
  d.background = {1, 1, 1};
  RenderOptions o;
  o.background = d.background;
  o.sh_degree = 0;
  for (int k = 0; k < views + 2; ++k) {
    float a = 6.2831853f * (k + (k >= views ? 0.5f : 0.f)) / views;
    float el = 0.4f * std::sin(3.f * a);
    std::array<float, 3> eye = {3.f * std::cos(a) * std::cos(el), 3.f * std::sin(el),
                                3.f * std::sin(a) * std::cos(el)};
    View v;
    v.cam = Camera::look_at(eye, {0, 0, 0}, {0, 1, 0}, float(size), size, size);
    RenderImages im = r.render(v.cam, o);
    v.rgb = ImageF(size, size, 3);
    for (size_t i = 0; i < v.rgb.pixels(); ++i)
      for (int c = 0; c < 3; ++c) v.rgb.data()[i * 3 + c] = im.color.data()[i * 4 + c];
    (k < views ? d.train : d.test).push_back(std::move(v));
  }
  d.extent = 1.1f * 3.f;
  return d;
}
// The small run most cases train: random Gaussians in a 0.7 m box,
// densified every `densify` iterations from iteration `densify` on.
TrainOptions small_run(uint32_t iters, uint32_t sh_degree, uint32_t init_points, uint32_t densify) {
  TrainOptions o;
  o.iters = iters;
  o.sh_degree = sh_degree;
  o.init_points = init_points;
  o.init_box = 0.7f;
  o.densify_from = densify;
  o.densify_every = densify;
  return o;
}

}  // namespace

TEST_CASE("splat training recovers a small synthetic scene", "[splat][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = synthetic_dataset(ctx, 16, 64);
  TrainOptions o = small_run(300, 1, 400, 100);
  o.sh_every = 150;
  o.densify_until = 250;
  o.opacity_reset_every = 0;
  o.max_gaussians = 3000;
  Trainer t(ctx, d, o);
  auto [p0, s0] = t.evaluate(d.test);
  Timer timer;
  StepStats st;
  for (uint32_t i = 0; i < o.iters; ++i) st = t.step();
  double secs = timer.ms() / 1000;
  auto [p1, s1] = t.evaluate(d.test);
  INFO("held-out PSNR " << p0 << " -> " << p1 << " dB, SSIM " << s0 << " -> " << s1 << ", " << st.gaussians
                        << " Gaussians, " << secs << " s");
  CHECK(p1 > 25.0);  // 41 dB after 600 iterations when this was written
  CHECK(p1 > p0 + 10.0);
  CHECK(s1 > 0.9);
  CHECK(st.gaussians > 400);    // densification grew the model
  CHECK(st.gaussians <= 3000);  // within the budget
  CHECK(t.active_sh() == 1);
}

TEST_CASE("splat MCMC densification: dead Gaussians move onto live ones; growth stops at the cap",
          "[splat][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = synthetic_dataset(ctx, 4, 32);
  // 100 live Gaussians near the origin and 100 dead ones far behind the cameras.
  Model init = random_model(200, {-0.5f, -0.5f, -0.5f, 0.5f, 0.5f, 0.5f}, 0, 5);
  for (size_t i = 100; i < 200; ++i) {
    init.opacities[i] = -10.f;
    for (int a = 0; a < 3; ++a) init.means[i * 3 + a] = 50.f + float(i);
  }
  TrainOptions o;
  o.iters = 1;
  o.sh_degree = 0;
  o.densify_from = 0;
  o.densify_every = 1;  // relocate after the first step
  o.init_points = 200;
  o.max_gaussians = 205;
  o.mcmc = true;
  Trainer t(ctx, d, o, &init);
  t.step();
  Model m = t.model();
  REQUIRE(m.size() == 205);  // 1.05 * 200 = 210, capped at 205
  for (size_t i = 0; i < m.size(); ++i) {
    INFO("Gaussian " << i);
    CHECK(1 / (1 + std::exp(-m.opacities[i])) > o.prune_opacity);
    for (int a = 0; a < 3; ++a)
      CHECK(std::abs(m.means[i * 3 + a]) < 1.f);  // on a live one (plus a step's noise)
  }
  TrainOptions bad = o;
  bad.max_gaussians = 0;
  REQUIRE_THROWS_AS(Trainer(ctx, d, bad), Error);
}

TEST_CASE("splat MCMC training recovers a small synthetic scene", "[splat][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = synthetic_dataset(ctx, 16, 64);
  TrainOptions o = small_run(300, 0, 400, 50);
  o.max_gaussians = 480;
  o.mcmc = true;
  Trainer t(ctx, d, o);
  auto [p0, s0] = t.evaluate(d.test);
  StepStats st;
  for (uint32_t i = 0; i < o.iters; ++i) st = t.step();
  auto [p1, s1] = t.evaluate(d.test);
  INFO("held-out PSNR " << p0 << " -> " << p1 << " dB, SSIM " << s1 << ", " << st.gaussians << " Gaussians");
  CHECK(st.gaussians == 480);  // 400 * 1.05^k, capped
  CHECK(p1 > 25.0);            // 34.5 dB when this was written
  CHECK(p1 > p0 + 10.0);
}

TEST_CASE("splat deterministic training reruns bit-identically", "[splat][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = synthetic_dataset(ctx, 4, 32);
  TrainOptions o = small_run(20, 0, 200, 10);
  o.deterministic = true;
  auto run = [&] {
    Trainer t(ctx, d, o);
    for (uint32_t i = 0; i < o.iters; ++i) t.step();
    return t.model().flatten();
  };
  auto a = run(), b = run();
  REQUIRE(a.size() == b.size());
  REQUIRE(std::memcmp(a.data(), b.data(), a.size() * 4) == 0);
}

TEST_CASE("splat checkpoint: the Adam state round-trips; bad files are refused", "[splat][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = synthetic_dataset(ctx, 4, 32);
  TrainOptions o = small_run(20, 0, 200, 10);
  const std::string dir = test::scratch("splat-resume").string();
  std::filesystem::create_directories(dir);
  const std::string state = dir + "/checkpoint_adam.bin", again = dir + "/again.bin";

  Trainer first(ctx, d, o);
  for (int i = 0; i < 20; ++i) first.step();  // densifies at 10: moments follow their Gaussians
  first.save_optimizer(state);
  Model m = first.model();
  Trainer resumed(ctx, d, o, &m);
  resumed.set_iteration(20);
  resumed.load_optimizer(state);
  resumed.save_optimizer(again);
  std::vector<uint8_t> a = read_file(state), b = read_file(again);
  REQUIRE(a.size() > 24 + 8 * m.param_floats() + 8 * m.size());
  CHECK(a == b);
  CHECK(resumed.iteration() == 20);
  // The moments are not all zero: there is something to keep.
  size_t nonzero = 0;
  for (size_t i = 24; i + 4 <= 24 + 8 * m.param_floats(); i += 4)
    nonzero += a[i] | a[i + 1] | a[i + 2] | a[i + 3];
  CHECK(nonzero > m.param_floats() / 2);
  resumed.step();

  // Deterministic: stopped at 13 (densification statistics half gathered,
  // mid-epoch of the view order) and resumed, 20 iterations end bit-identical
  // to an uninterrupted run, through the densification at 20.
  TrainOptions od = o;
  od.deterministic = true;
  Trainer straight(ctx, d, od);
  for (int i = 0; i < 20; ++i) straight.step();
  Trainer part(ctx, d, od);
  for (int i = 0; i < 13; ++i) part.step();
  part.save_optimizer(state);
  Model pm = part.model();
  Trainer cont(ctx, d, od, &pm);
  cont.load_optimizer(state);
  REQUIRE(cont.iteration() == 13);
  for (int i = 13; i < 20; ++i) cont.step();
  auto x = straight.model().flatten(), y = cont.model().flatten();
  REQUIRE(x.size() == y.size());
  REQUIRE(std::memcmp(x.data(), y.data(), x.size() * 4) == 0);

  // Bad files name the file: truncated, and another model's state.
  std::ofstream(dir + "/short.bin", std::ios::binary).write(reinterpret_cast<const char*>(a.data()), 100);
  REQUIRE_THROWS_WITH(resumed.load_optimizer(dir + "/short.bin"), Catch::Contains("short.bin"));
  TrainOptions o2 = o;
  o2.init_points = 100;
  Trainer other(ctx, d, o2);
  REQUIRE_THROWS_WITH(other.load_optimizer(state), Catch::Contains("n:"));
  std::filesystem::remove_all(dir);
}
