#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <set>

#include "core/error.h"
#include "cpu_reference.h"
#include "gpu/context.h"
#include "scenes.h"
#include "splat/renderer.h"
#include "splat/splat_interface.h"
#include "test_util.h"

using namespace px;
using namespace px::splat;

namespace {

double max_abs_diff(const ImageF& a, const ref::Image4& b) {
  double m = 0;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x)
      for (int c = 0; c < 4; ++c)
        m = std::max(m, std::abs(double(a.at(x, y, c)) - b.rgba[(size_t(y) * b.w + x) * 4 + c]));
  return m;
}

Camera turned_camera() {
  // Rotated 20 degrees about y and shifted: exercises R and t.
  Camera c = sc::test_camera(83, 61);
  float a = 0.35f;
  c.R = {std::cos(a), 0, -std::sin(a), 0, 1, 0, std::sin(a), 0, std::cos(a)};
  c.t = {0.3f, -0.1f, 0.4f};
  return c;
}

}  // namespace

TEST_CASE("splat forward matches the CPU reference on small random scenes", "[splat][forward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  struct Case {
    size_t n;
    uint32_t deg;
    bool aa;
    Camera cam;
    std::array<float, 3> bg;
  };
  std::vector<Case> cases = {{1, 0, false, sc::test_camera(), {0, 0, 0}},
                             {7, 1, false, sc::test_camera(16, 16), {1, 1, 1}},
                             {60, 3, false, sc::test_camera(), {0.2f, 0.5f, 0.9f}},
                             {200, 2, true, turned_camera(), {1, 1, 1}},
                             {300, 3, true, sc::test_camera(33, 17), {0, 0, 0}}};
  uint32_t seed = 1;
  for (auto& c : cases) {
    INFO("n = " << c.n << " degree = " << c.deg << " aa = " << c.aa << " size " << c.cam.width << "x"
                << c.cam.height);
    Model m = sc::random_scene(c.n, c.deg, seed++);
    r.set_model(m);
    RenderOptions o;
    o.sh_degree = c.deg;
    o.antialiased = c.aa;
    o.background = c.bg;
    RenderImages im = r.render(c.cam, o);
    auto ref = ref::render(sc::to_double(m.flatten()), m.size(), int(m.coeffs()), c.cam, o);
    CHECK(max_abs_diff(im.color, ref) < 2e-3);
    double dmax = 0;
    for (size_t i = 0; i < ref.depth.size(); ++i)
      dmax = std::max(dmax, std::abs(double(im.depth.data()[i]) - ref.depth[i]) / (1 + ref.depth[i]));
    CHECK(dmax < 2e-3);
    // Something was drawn: the scene is not trivially empty.
    double cov = 0;
    for (size_t i = 0; i < ref.depth.size(); ++i) cov += ref.rgba[i * 4 + 3];
    CHECK(cov > 0.5);
  }
}

TEST_CASE("splat binning: each Gaussian once in every tile it can blend in, in depth order",
          "[splat][binning]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  Model m = sc::random_scene(500, 0, 77, -2.8f, -1.2f);
  Camera cam = sc::test_camera(100, 70);
  r.set_model(m);
  RenderOptions o;
  o.sh_degree = 0;
  r.render(cam, o);
  auto proj = r.projected();
  auto counts = r.tiles_touched();
  auto keys = r.sorted_keys();
  auto gs = r.sorted_gaussians();
  auto ranges = r.tile_ranges();
  int tiles_x = (cam.width + 15) / 16, tiles_y = (cam.height + 15) / 16;
  REQUIRE(keys.size() == r.intersections());
  uint64_t total = 0;
  for (auto c : counts) total += c;
  REQUIRE(total == keys.size());
  REQUIRE(r.key_bits() == 32);        // 35 tiles need 6 tile bits,
  REQUIRE(r.depth_key_bits() == 26);  // leaving 26 for the depth
  // The depth key as splat_depth_key computes it (PX_SPLAT_DEPTH_SPAN).
  auto depth_key = [&](float z) {
    uint32_t zb, nb;
    float near = float(PX_SPLAT_NEAR);
    std::memcpy(&zb, &z, 4);
    std::memcpy(&nb, &near, 4);
    return std::min<uint32_t>((zb - nb) >> (PX_SPLAT_DEPTH_SPAN - 26), (1u << 26) - 1);
  };
  // Wanted: the tiles of a Gaussian's rectangle whose pixel centres the
  // ellipse d^T Q d <= 2 ln(255 op) reaches (tile_hits). The minimum of the
  // form over the tile is found here by brute force over its 256 pixel
  // centres, in double; cases within 1e-2 of the threshold may go either way.
  auto tile_min = [&](size_t g, int tx, int ty) {
    double x = proj[g].x, y = proj[g].y, A = proj[g].conic_a, B = proj[g].conic_b, C = proj[g].conic_c;
    double best = 1e300;
    for (int py = 0; py < 16; ++py)
      for (int px = 0; px < 16; ++px) {
        double dx = tx * 16 + px + 0.5 - x, dy = ty * 16 + py + 0.5 - y;
        best = std::min(best, A * dx * dx + 2 * B * dx * dy + C * dy * dy);
      }
    return best;
  };
  size_t checked = 0, dropped = 0;
  for (int t = 0; t < tiles_x * tiles_y; ++t) {
    int tx = t % tiles_x, ty = t / tiles_x;
    std::multiset<uint32_t> want, maybe, got;
    for (size_t g = 0; g < m.size(); ++g) {
      if (!counts[g]) continue;
      float x = proj[g].x, y = proj[g].y, rx = proj[g].rx, ry = proj[g].ry;
      int x0 = std::clamp(int(std::floor((x - rx) / 16.f)), 0, tiles_x),
          x1 = std::clamp(int(std::ceil((x + rx) / 16.f)), 0, tiles_x);
      int y0 = std::clamp(int(std::floor((y - ry) / 16.f)), 0, tiles_y),
          y1 = std::clamp(int(std::ceil((y + ry) / 16.f)), 0, tiles_y);
      if (!(tx >= x0 && tx < x1 && ty >= y0 && ty < y1)) continue;
      double tau = 2 * std::log(255.0 * proj[g].opacity), q = tile_min(g, tx, ty);
      if (q <= tau - 1e-2) want.insert(uint32_t(g));
      else if (q <= tau + 1e-2) maybe.insert(uint32_t(g));
      else ++dropped;
    }
    uint32_t b = ranges[2 * t], e = ranges[2 * t + 1];
    REQUIRE(b <= e);
    float prev = -1;
    uint32_t prev_g = 0;
    for (uint32_t i = b; i < e; ++i) {
      REQUIRE((keys[i] >> 26) == uint32_t(t));
      float d = proj[gs[i]].depth;
      REQUIRE((keys[i] & ((1u << 26) - 1)) == depth_key(d));
      // In depth order; within one depth step, in Gaussian order (stable sort).
      if (i > b && depth_key(d) == depth_key(prev)) REQUIRE(gs[i] > prev_g);
      else REQUIRE(d >= prev);
      prev = d, prev_g = gs[i];
      got.insert(gs[i]);
    }
    for (auto g : want) REQUIRE(got.count(g) == 1);
    for (auto g : got) REQUIRE((want.count(g) + maybe.count(g)) == 1);
    checked += got.size();
  }
  CHECK(checked == keys.size());
  CHECK(checked > 500);  // the scene really overlaps several tiles per Gaussian
  CHECK(dropped > 50);   // and the exact test leaves out rectangle corners
}

TEST_CASE("splat invariance: Gaussians outside the view change nothing", "[splat][forward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  Model m = sc::random_scene(80, 3, 4);
  Camera cam = sc::test_camera();
  RenderOptions o;
  r.set_model(m);
  RenderImages a = r.render(cam, o);
  Model m2 = m;
  Model extra = sc::random_scene(3, 3, 99);
  extra.means[2] = -3.f;                         // behind the camera
  extra.means[3] = 40.f, extra.means[5] = 3.f;   // far right of the frustum
  extra.means[7] = -30.f, extra.means[8] = 2.f;  // far above
  for (size_t i = 0; i < 3; ++i) m2.push_from(extra, i);
  r.set_model(m2);
  RenderImages b = r.render(cam, o);
  auto counts = r.tiles_touched();
  CHECK(counts[80] == 0);
  CHECK(counts[81] == 0);
  CHECK(counts[82] == 0);
  REQUIRE(a.color.storage() == b.color.storage());
  REQUIRE(a.depth.storage() == b.depth.storage());
}

namespace {
// Random weights: loss = sum w * rgb.
ImageF random_weights(const Camera& cam, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> U(-1.f, 1.f);
  ImageF w(cam.width, cam.height, 3);
  for (auto& v : w.storage()) v = U(rng);
  return w;
}
double weighted_loss(const ref::Image4& im, const ImageF& w) {
  double s = 0;
  for (int y = 0; y < im.h; ++y)
    for (int x = 0; x < im.w; ++x)
      for (int c = 0; c < 3; ++c) s += w.at(x, y, c) * im.rgba[(size_t(y) * im.w + x) * 4 + c];
  return s;
}
}  // namespace

TEST_CASE("splat backward matches finite differences for every parameter group", "[splat][backward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  struct Case {
    uint32_t deg;
    bool aa;
    std::array<float, 3> bg;
    bool det;
  };
  for (Case c : {Case{3, false, {0.3f, 0.6f, 0.9f}, false}, Case{2, true, {0, 0, 0}, true}}) {
    INFO("degree " << c.deg << " aa " << c.aa << " deterministic " << c.det);
    Model m = sc::random_scene(12, c.deg, 21 + c.deg, -2.3f, -1.6f);
    Camera cam = sc::test_camera(48, 40);
    RenderOptions o;
    o.sh_degree = c.deg;
    o.antialiased = c.aa;
    o.background = c.bg;
    o.deterministic = c.det;
    ImageF w = random_weights(cam, 5);
    r.set_model(m);
    r.forward_backward(cam, o, w);
    auto grad = r.gradients();
    auto P = sc::to_double(m.flatten());
    const size_t N = m.size(), K = m.coeffs();
    struct Group {
      const char* name;
      size_t begin, end;
    };
    std::vector<Group> groups = {{"means", 0, 3 * N},           {"log_scales", 3 * N, 6 * N},
                                 {"quats", 6 * N, 10 * N},      {"opacity", 10 * N, 11 * N},
                                 {"sh_dc", 11 * N, 11 * N + 3}, {"sh", 11 * N, 11 * N + 3 * K * N}};
    const double l0 = weighted_loss(ref::render(P, N, int(K), cam, o), w);
    for (auto& gr : groups) {
      double scale = 0;
      std::vector<double> fd(gr.end - gr.begin), kink(gr.end - gr.begin);
      for (size_t i = gr.begin; i < gr.end; ++i) {
        const double eps = 1e-5;
        auto Pp = P, Pm = P;
        Pp[i] += eps;
        Pm[i] -= eps;
        double lp = weighted_loss(ref::render(Pp, N, int(K), cam, o), w);
        double lm = weighted_loss(ref::render(Pm, N, int(K), cam, o), w);
        fd[i - gr.begin] = (lp - lm) / (2 * eps);
        // One-sided differences disagree where a pixel crosses a hard
        // threshold (1/255 skip, T stop, tile rectangle): no gradient exists there.
        kink[i - gr.begin] = std::abs((lp - l0) - (l0 - lm)) / eps;
        scale = std::max(scale, std::abs(fd[i - gr.begin]));
      }
      INFO("group " << gr.name << " scale " << scale);
      REQUIRE(scale > 1e-3);  // the group has gradient to check
      size_t bad = 0, kinks = 0;
      double worst = 0;
      for (size_t i = gr.begin; i < gr.end; ++i) {
        double e = std::abs(grad[i] - fd[i - gr.begin]);
        double tol = 2e-3 * scale + 1e-2 * std::abs(fd[i - gr.begin]);
        if (kink[i - gr.begin] > tol) {
          ++kinks;
          continue;
        }
        worst = std::max(worst, e / scale);
        if (e > tol) {
          ++bad;
          UNSCOPED_INFO(gr.name << "[" << i - gr.begin << "] gpu " << grad[i] << " fd " << fd[i - gr.begin]);
        }
      }
      INFO("worst relative error " << worst << ", " << kinks << " elements at a discontinuity skipped");
      CHECK(bad == 0);
      CHECK(kinks * 20 <= (gr.end - gr.begin) + 20);  // at most 5% (+1) skipped
    }
  }
}

TEST_CASE("splat deterministic backward gives bit-identical reruns; all modes agree", "[splat][backward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  Model m = sc::random_scene(400, 3, 8);
  Camera cam = sc::test_camera(96, 64);
  ImageF w = random_weights(cam, 2);
  r.set_model(m);
  RenderOptions o;
  o.deterministic = true;
  r.forward_backward(cam, o, w);
  auto g1 = r.gradients();
  r.forward_backward(cam, o, w);
  auto g2 = r.gradients();
  REQUIRE(std::memcmp(g1.data(), g2.data(), g1.size() * 4) == 0);
  o.deterministic = false;
  o.force_cas = true;
  r.forward_backward(cam, o, w);
  auto g3 = r.gradients();
  o.force_cas = false;
  r.forward_backward(cam, o, w);
  auto g4 = r.gradients();
  double scale = 0;
  for (float v : g1) scale = std::max(scale, double(std::abs(v)));
  REQUIRE(scale > 0);
  px::test::expect_near(g3, g1, 1e-4 * scale, 1e-4);
  px::test::expect_near(g4, g1, 1e-4 * scale, 1e-4);
}

TEST_CASE("splat fused Adam step equals the gradient pass then Adam; regularisers add their gradients",
          "[splat][backward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  Model m = sc::random_scene(300, 3, 12);
  Camera cam = sc::test_camera(96, 64);
  ImageF w = random_weights(cam, 4);
  RenderOptions o;
  o.sh_degree = 1;  // 4 of the 16 stored coefficients are active
  o.deterministic = true;
  const size_t N = m.size(), K = m.coeffs(), KA = 4, n = m.param_floats();
  const auto P = m.flatten();

  // Regularisers: their gradients are exactly the closed forms.
  BackwardOptions reg;
  reg.opacity_reg = 0.3f, reg.scale_reg = 0.2f;
  r.set_model(m);
  r.forward_backward(cam, o, w);
  const auto g0 = r.gradients();
  r.forward_backward(cam, o, w, reg);
  const auto g = r.gradients();
  // (float sums: the difference carries the rounding of the larger gradient)
  auto added = [&](size_t i) {
    return Approx(double(g[i]) - g0[i]).epsilon(1e-3).margin(1e-6 * std::abs(g0[i]));
  };
  for (size_t i = 0; i < N; ++i) {
    double sg = 1 / (1 + std::exp(-double(P[10 * N + i])));
    REQUIRE(0.3 / N * sg * (1 - sg) == added(10 * N + i));
    for (size_t a = 0; a < 3; ++a)
      REQUIRE(0.2 / (3 * N) * std::exp(double(P[3 * N + 3 * i + a])) == added(3 * N + 3 * i + a));
  }

  // Moments from earlier steps (zero on the inactive coefficients, as
  // training leaves them), then one step at t = 3.
  std::mt19937 rng(9);
  std::uniform_real_distribution<float> U(-1e-2f, 1e-2f);
  std::vector<float> m0(n), v0(n);
  auto inactive = [&](size_t i) { return i >= 11 * N && ((i - 11 * N) / 3) % K >= KA; };
  for (size_t i = 0; i < n; ++i) {
    m0[i] = inactive(i) ? 0.f : U(rng);
    v0[i] = inactive(i) ? 0.f : std::abs(U(rng) * U(rng));
  }
  gpu::Buffer mb(ctx, n * 4), vb(ctx, n * 4);
  mb.upload(m0);
  vb.upload(v0);
  BackwardOptions bo = reg;
  bo.m = &mb, bo.v = &vb;
  bo.adam = {0.9f, 0.999f, 1e-15f, float(1 - std::pow(0.9, 3)), float(1 - std::pow(0.999, 3))};
  bo.lr_means = 1e-3f, bo.lr_scales = 5e-3f, bo.lr_quats = 1e-3f, bo.lr_opacities = 0.05f, bo.lr_dc = 2.5e-3f,
  bo.lr_rest = 1.25e-4f;
  r.set_model(m);
  r.forward_backward(cam, o, w, bo);
  const auto p1 = r.download_model().flatten();
  const auto m1 = mb.download<float>(n), v1 = vb.download<float>(n);
  size_t stepped = 0;
  for (size_t i = 0; i < n; ++i) {
    INFO("parameter " << i << " of " << n);
    if (inactive(i)) {  // untouched
      REQUIRE(p1[i] == P[i]);
      REQUIRE(m1[i] == 0.f);
      REQUIRE(v1[i] == 0.f);
      continue;
    }
    double lr = i < 3 * N                     ? bo.lr_means
                : i < 6 * N                   ? bo.lr_scales
                : i < 10 * N                  ? bo.lr_quats
                : i < 11 * N                  ? bo.lr_opacities
                : ((i - 11 * N) / 3) % K == 0 ? bo.lr_dc
                                              : bo.lr_rest;
    const float b1 = bo.adam.beta1, b2 = bo.adam.beta2;  // 1 - b in float, as the kernel
    double mm = double(b1) * m0[i] + double(1.f - b1) * g[i],
           vv = double(b2) * v0[i] + double(1.f - b2) * g[i] * g[i];
    double pp = P[i] - lr * (mm / bo.adam.bias1) / (std::sqrt(vv / bo.adam.bias2) + 1e-15);
    // (margins: the float rounding of the terms, which may cancel)
    REQUIRE(m1[i] == Approx(mm).epsilon(1e-5).margin(1e-6 * (std::abs(m0[i]) + std::abs(g[i]))));
    REQUIRE(v1[i] == Approx(vv).epsilon(1e-5).margin(1e-15));
    REQUIRE(p1[i] == Approx(pp).epsilon(1e-5).margin(1e-7));
    stepped += p1[i] != P[i];
  }
  CHECK(stepped > n / 4);
  REQUIRE_THROWS_AS(r.gradients(), Error);  // the fused pass wrote none
}

TEST_CASE("splat kernels' binding and address variants give the same bits", "[splat][backward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  Model m = sc::random_scene(300, 3, 14);
  Camera cam = sc::test_camera(96, 64);
  ImageF w = random_weights(cam, 6);
  const size_t n = m.param_floats();
  struct Out {
    std::vector<float> image, grads, params, m, v, densify;
  };
  auto run = [&](int bindings) {
    RenderOptions o;
    o.deterministic = true;
    o.bindings = bindings;
    Out out;
    r.set_model(m);
    out.image = r.render(cam, o).color.storage();
    r.forward_backward(cam, o, w);
    out.grads = r.gradients();
    gpu::Buffer mb(ctx, n * 4), vb(ctx, n * 4);
    mb.upload(std::vector<float>(n, 1e-3f));
    vb.upload(std::vector<float>(n, 1e-6f));
    BackwardOptions bo;
    bo.m = &mb, bo.v = &vb;
    bo.adam = {0.9f, 0.999f, 1e-15f, 0.1f, 0.001f};
    bo.lr_means = bo.lr_scales = bo.lr_quats = bo.lr_opacities = bo.lr_dc = bo.lr_rest = 1e-3f;
    r.forward_backward(cam, o, w, bo);
    out.params = r.download_model().flatten();
    out.m = mb.download<float>(n);
    out.v = vb.download<float>(n);
    out.densify = r.densify().download<float>(2 * m.size());
    return out;
  };
  const Out a = run(0), b = run(1);
  REQUIRE(a.image == b.image);
  REQUIRE(a.grads == b.grads);
  REQUIRE(a.params == b.params);
  REQUIRE(a.m == b.m);
  REQUIRE(a.v == b.v);
  REQUIRE(a.densify == b.densify);
  REQUIRE(a.params != m.flatten());  // the step moved something
}

TEST_CASE("splat parameters larger than one binding take the address variants", "[splat][forward]") {
  gpu::Context& ctx = gpu::default_context();
  const uint64_t range = ctx.features().max_storage_buffer_range;
  // SH degree 3: 59 floats per Gaussian, just over one binding.
  const size_t n = size_t(range / (59 * 4)) + 1000;
  if (n > 4'000'000) {
    WARN("this device binds " << range << " bytes: too large a model to test");
    return;
  }
  Model m = sc::random_scene(n, 3, 31);
  Renderer r(ctx);
  r.set_model(m);
  Camera cam = sc::test_camera(32, 24);
  RenderOptions o;
  o.bindings = 1;
  REQUIRE_THROWS_WITH(r.render(cam, o), Catch::Contains("project_fwd needs") && Catch::Contains("bindings"));
  o.bindings = 0;
  const auto a = r.render(cam, o).color.storage();
  o.bindings = -1;  // the default falls back to addresses
  const auto b = r.render(cam, o).color.storage();
  REQUIRE(a == b);
  REQUIRE(*std::max_element(a.begin(), a.end()) > 0.f);
}

TEST_CASE("splat renders an empty model as the background, and a fully culled one too", "[splat][forward]") {
  gpu::Context& ctx = gpu::default_context();
  Renderer r(ctx);
  Model empty;
  empty.sh_degree = 0;
  r.set_model(empty);
  RenderOptions o;
  o.background = {0.25f, 0.5f, 1.f};
  Camera cam = sc::test_camera(20, 17);
  RenderImages a = r.render(cam, o);
  REQUIRE(r.intersections() == 0);
  for (int y = 0; y < 17; ++y)
    for (int x = 0; x < 20; ++x) {
      REQUIRE(a.color.at(x, y, 0) == 0.25f);
      REQUIRE(a.color.at(x, y, 2) == 1.f);
      REQUIRE(a.color.at(x, y, 3) == 0.f);
    }
  Model behind = sc::random_scene(5, 0, 3);
  for (size_t i = 0; i < 5; ++i) behind.means[i * 3 + 2] = -behind.means[i * 3 + 2];
  r.set_model(behind);
  RenderImages b = r.render(cam, o);
  REQUIRE(r.intersections() == 0);
  REQUIRE(b.color.storage() == a.color.storage());
  // Backward on it: all gradients zero, no crash.
  ImageF w(20, 17, 3, 1.f);
  r.forward_backward(cam, o, w);
  for (float g : r.gradients()) REQUIRE(g == 0.f);
}
