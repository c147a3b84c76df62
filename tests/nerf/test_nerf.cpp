#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <random>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"
#include "gpu/context.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "learn/metrics.h"
#include "nerf/dataset.h"
#include "nerf/gpu_field.h"
#include "nerf/nerf.h"
#include "nerf/synthetic.h"
#include "nerf/tools.h"
#include "test_util.h"

using namespace px;
using namespace px::nerf;

namespace {

// A small model: T = 2^14 so levels 0-1 are dense and 2-15 hashed.
Config small_config() {
  Config c;
  c.log2_table = 14;
  c.occ_res = 32;
  return c;
}

// Grid features of order 1 so the encoding is far from zero.
Model test_model(uint32_t seed = 3) {
  Model m = Model::create(small_config());
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  for (uint32_t i = 0; i < m.mlp_offset(); ++i) m.params[i] = u(rng);
  return m;
}

std::vector<std::array<float, 8>> test_samples(const Model& m, uint32_t n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<std::array<float, 8>> s;
  for (uint32_t i = 0; i < n; ++i) {
    float p[3] = {u(rng), u(rng), u(rng)};
    // Every third point sits exactly on a cell border of some level; a few on the cube's faces.
    if (i % 3 == 1) {
      int l = int(i % PX_NERF_LEVELS);
      for (float& x : p) x = (std::floor(x * m.grid.scale[l]) + 0.5f) / m.grid.scale[l];
    }
    if (i % 17 == 5) p[i % 3] = (i % 2) ? 1.f : 0.f;
    float d[3] = {u(rng) - 0.5f, u(rng) - 0.5f, u(rng) - 0.5f};
    float n2 = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    s.push_back({std::clamp(p[0], 0.f, 1.f), std::clamp(p[1], 0.f, 1.f), std::clamp(p[2], 0.f, 1.f), 0.01f,
                 d[0] / n2, d[1] / n2, d[2] / n2, 0.5f});
  }
  return s;
}

double max_abs(const std::vector<float>& v) {
  double m = 0;
  for (float x : v) m = std::max(m, double(std::abs(x)));
  return m;
}

}  // namespace

TEST_CASE("grid layout: dense coarse levels, hashed fine levels, Nmax = 2048 * aabb_scale", "[nerf]") {
  Config c;  // defaults: T = 2^19
  NerfGrid g = make_grid(c);
  REQUIRE(g.scale[0] == Approx(15.f));
  REQUIRE(g.scale[15] == Approx(2047.f).epsilon(1e-4));
  int dense = 0;
  for (int l = 0; l < 16; ++l) {
    dense += g.dense[l];
    if (g.dense[l]) REQUIRE(uint64_t(g.res[l]) * g.res[l] * g.res[l] <= (1u << 19));
    else REQUIRE(g.size[l] == (1u << 19));
    if (l) REQUIRE(g.offset[l] == g.offset[l - 1] + g.size[l - 1]);
  }
  REQUIRE(dense >= 3);
  REQUIRE(g.dense[15] == 0);
  c.aabb_scale = 4;
  REQUIRE(make_grid(c).scale[15] == Approx(8191.f).epsilon(1e-4));
  c.aabb_scale = 3;
  REQUIRE_THROWS_AS(make_grid(c), Error);
}

TEST_CASE("hash encoding and field forward match the CPU reference", "[nerf]") {
  gpu::Context& ctx = gpu::default_context();
  Model m = test_model();
  GpuField f(ctx, m);
  for (uint32_t n : {1u, 7u, 1023u}) {
    INFO("n = " << n);
    auto s = test_samples(m, n, n);
    auto raw = f.forward(s);
    auto enc = f.activations(0, n);
    double max_err_enc = 0, max_err_raw = 0;
    for (uint32_t i = 0; i < n; ++i) {
      Vec3 p{s[i][0], s[i][1], s[i][2]}, d{s[i][4], s[i][5], s[i][6]};
      FieldEval e = field_forward(m, p, d);
      for (int k = 0; k < PX_NERF_ENC; ++k)
        max_err_enc = std::max(max_err_enc, double(std::abs(e.enc[k] - enc[i * 32 + k])));
      for (int k = 0; k < 4; ++k)
        max_err_raw =
            std::max(max_err_raw, double(std::abs(e.raw[k] - raw[i * 4 + k])) / (1 + std::abs(e.raw[k])));
    }
    REQUIRE(max_err_enc < 1e-5);
    REQUIRE(max_err_raw < 1e-4);
  }
}

TEST_CASE("CPU reference gradients match finite differences", "[nerf]") {
  Model m = test_model(5);
  auto s = test_samples(m, 4, 11);
  std::mt19937 rng(2);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<std::array<float, 4>> dr(s.size());
  for (auto& d : dr) d = {u(rng), u(rng), u(rng), u(rng)};
  auto loss = [&](const Model& mm) {
    double l = 0;
    for (size_t i = 0; i < s.size(); ++i) {
      FieldEval e = field_forward(mm, {s[i][0], s[i][1], s[i][2]}, {s[i][4], s[i][5], s[i][6]});
      for (int k = 0; k < 4; ++k) l += double(dr[i][k]) * e.raw[k];
    }
    return l;
  };
  std::vector<float> g(m.params.size(), 0.f);
  for (size_t i = 0; i < s.size(); ++i)
    field_backward(m, {s[i][0], s[i][1], s[i][2]}, {s[i][4], s[i][5], s[i][6]}, dr[i], g);
  // Probe the largest-gradient entries of each matrix and of the grid.
  const uint32_t mo = m.mlp_offset();
  const uint32_t ranges[6][2] = {{0, mo},
                                 {mo + PX_NERF_WD1, mo + PX_NERF_WD2},
                                 {mo + PX_NERF_WD2, mo + PX_NERF_WC1},
                                 {mo + PX_NERF_WC1, mo + PX_NERF_WC2},
                                 {mo + PX_NERF_WC2, mo + PX_NERF_WC3},
                                 {mo + PX_NERF_WC3, mo + PX_NERF_MLP_PARAMS}};
  for (auto& r : ranges) {
    std::vector<uint32_t> idx;
    for (uint32_t i = r[0]; i < r[1]; ++i)
      if (g[i] != 0.f) idx.push_back(i);
    REQUIRE(!idx.empty());
    std::partial_sort(idx.begin(), idx.begin() + std::min<size_t>(4, idx.size()), idx.end(),
                      [&](uint32_t a, uint32_t b) { return std::abs(g[a]) > std::abs(g[b]); });
    for (size_t j = 0; j < std::min<size_t>(4, idx.size()); ++j) {
      uint32_t i = idx[j];
      Model mp = m, mn = m;
      const float h = 1e-2f * std::max(1e-2f, std::abs(m.params[i]));
      mp.params[i] += h;
      mn.params[i] -= h;
      double fd = (loss(mp) - loss(mn)) / (double(mp.params[i]) - mn.params[i]);
      INFO("param " << i << " analytic " << g[i] << " fd " << fd);
      REQUIRE(std::abs(fd - g[i]) <= 2e-2 * std::abs(g[i]) + 1e-4);
    }
  }
}

TEST_CASE("GPU backward (grid atomics and weight gradients) matches the CPU reference", "[nerf]") {
  gpu::Context& ctx = gpu::default_context();
  Model m = test_model(7);
  GpuField f(ctx, m);
  const uint32_t n = 333;
  auto s = test_samples(m, n, 99);
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<std::array<float, 4>> dr(n);
  for (auto& d : dr) d = {u(rng), u(rng), u(rng), u(rng)};
  std::vector<float> ref(m.params.size(), 0.f);
  for (uint32_t i = 0; i < n; ++i)
    field_backward(m, {s[i][0], s[i][1], s[i][2]}, {s[i][4], s[i][5], s[i][6]}, dr[i], ref);
  double scale = max_abs(ref);
  REQUIRE(scale > 0);
  std::vector<GradMode> modes = {GradMode::cas};
  if (ctx.features().float_atomic_add) modes.push_back(GradMode::atomic);
  if (ctx.features().int64_atomics) modes.push_back(GradMode::fixed);
  for (GradMode mode : modes) {
    INFO("mode " << int(mode));
    auto g = f.backward(s, dr, mode);
    double err_grid = 0, err_mlp = 0, mlp_scale = 0;
    for (uint32_t i = 0; i < m.mlp_offset(); ++i)
      err_grid = std::max(err_grid, double(std::abs(g[i] - ref[i])));
    for (uint32_t i = m.mlp_offset(); i < g.size(); ++i) {
      err_mlp = std::max(err_mlp, double(std::abs(g[i] - ref[i])));
      mlp_scale = std::max(mlp_scale, double(std::abs(ref[i])));
    }
    REQUIRE(err_grid <= 1e-4 * scale);
    REQUIRE(err_mlp <= 1e-4 * mlp_scale);
  }
  if (ctx.features().int64_atomics) {
    auto a = f.backward(s, dr, GradMode::fixed), b = f.backward(s, dr, GradMode::fixed);
    REQUIRE(std::memcmp(a.data(), b.data(), a.size() * 4) == 0);
  }
}

TEST_CASE("volume rendering gradients match finite differences, CPU and GPU", "[nerf]") {
  std::mt19937 rng(8);
  std::uniform_real_distribution<float> u(-1.f, 1.f);
  std::vector<std::vector<RaySample>> rays;
  std::vector<Vec3> gt;
  for (int r = 0; r < 9; ++r) {
    std::vector<RaySample> s;
    int n = r == 0 ? 1 : 3 + r * 7;
    float t = 0.2f;
    for (int i = 0; i < n; ++i) {
      float dt = 0.01f + 0.02f * (u(rng) + 1);
      // Ray 8 is dense enough to stop early (transmittance < 1e-4).
      s.push_back({{r == 8 ? 6.f + u(rng) : 2.f * u(rng) + 1.f, 2 * u(rng), 2 * u(rng), 2 * u(rng)}, dt, t});
      t += dt;
    }
    rays.push_back(s);
    gt.push_back({0.5f + 0.4f * u(rng), 0.5f + 0.4f * u(rng), 0.5f + 0.4f * u(rng)});
  }
  Vec3 bg{0.9f, 0.2f, 0.6f};
  REQUIRE(composite(rays[8], bg).used < rays[8].size());
  // CPU against finite differences of the L2 loss sum_c (C - gt)^2 / 3.
  auto loss = [&](const std::vector<RaySample>& s, const Vec3& g) {
    Composite c = composite(s, bg);
    double l = 0;
    for (int k = 0; k < 3; ++k) l += double(c.rgb[k] - g[k]) * (c.rgb[k] - g[k]) / 3.0;
    return l;
  };
  std::vector<std::vector<std::array<float, 4>>> ref;
  for (size_t r = 0; r < rays.size(); ++r) {
    Composite c = composite(rays[r], bg);
    Vec3 dC;
    for (int k = 0; k < 3; ++k) dC[k] = 2.f * (c.rgb[k] - gt[r][k]) / 3.f;
    ref.push_back(composite_backward(rays[r], bg, dC));
    for (size_t i = 0; i < std::min<size_t>(rays[r].size(), 6); ++i)
      for (int k = 0; k < 4; ++k) {
        if (i >= c.used) continue;
        auto sp = rays[r], sn = rays[r];
        float h = 1e-2f;
        sp[i].raw[k] += h;
        sn[i].raw[k] -= h;
        double fd = (loss(sp, gt[r]) - loss(sn, gt[r])) / (2 * h);
        INFO("ray " << r << " sample " << i << " channel " << k);
        REQUIRE(std::abs(fd - ref[r][i][k]) <= 2e-2 * std::abs(fd) + 1e-4);
      }
  }
  // GPU composite against the CPU reference (gt is quantised to 8 bits on the GPU).
  std::vector<Vec3> gtq = gt;
  for (auto& g : gtq)
    for (float& v : g) v = std::round(v * 255.f) / 255.f;
  for (size_t r = 0; r < rays.size(); ++r) {
    Composite c = composite(rays[r], bg);
    Vec3 dC;
    for (int k = 0; k < 3; ++k) dC[k] = 2.f * (c.rgb[k] - gtq[r][k]) / 3.f;
    ref[r] = composite_backward(rays[r], bg, dC);
  }
  gpu::Context& ctx = gpu::default_context();
  GpuField f(ctx, Model::create(small_config()));
  std::vector<float> gl;
  auto g = f.composite_train(rays, gtq, bg, gl);
  size_t o = 0;
  for (size_t r = 0; r < rays.size(); ++r) {
    REQUIRE(gl[r] == Approx(loss(rays[r], gtq[r])).margin(1e-6).epsilon(1e-4));
    for (size_t i = 0; i < rays[r].size(); ++i, ++o)
      for (int k = 0; k < 4; ++k) REQUIRE(g[4 * o + k] == Approx(ref[r][i][k]).margin(1e-6).epsilon(1e-3));
  }
}

TEST_CASE("occupancy updates follow instant-ngp's schedule: every step, then every clamp(step / 16, 1, 16)",
          "[nerf]") {
  std::vector<uint32_t> due;
  for (uint32_t s = 1; s <= 300; ++s)
    if (occupancy_update_due(s, 16)) due.push_back(s);
  // 1..31 each, then 32, 34, .. 46 (gap 2), 48, 51, .. (gap 3) ..., from 256 every 16.
  REQUIRE(std::count_if(due.begin(), due.end(), [](uint32_t s) { return s < 32; }) == 31);
  REQUIRE(std::count_if(due.begin(), due.end(), [](uint32_t s) { return s >= 32 && s < 48; }) == 8);
  REQUIRE(std::count_if(due.begin(), due.end(), [](uint32_t s) { return s >= 48 && s < 64; }) == 6);
  REQUIRE(std::vector<uint32_t>(due.end() - 3, due.end()) == std::vector<uint32_t>{256, 272, 288});
  REQUIRE(!occupancy_update_due(257, 16));
  REQUIRE(occupancy_update_due(1000, 4));
  REQUIRE(!occupancy_update_due(1001, 4));
}

TEST_CASE("the two-phase inference's prefix follows where rays stop", "[nerf]") {
  // Rays marching 100 samples that stop after 10: a prefix of 12 evaluates
  // 12 per ray (the smallest candidate >= 10), against 100 in one pass.
  REQUIRE(next_prefix(std::vector<uint32_t>(64, 100), std::vector<uint32_t>(64, 10)) == 12);
  // With three quarters going on to 60, 64 is cheaper (64 per ray) than 12
  // (12 + 3/4 x 88 = 78).
  std::vector<uint32_t> m(64, 100), u(64, 60);
  for (int r = 0; r < 16; ++r) u[size_t(r)] = 10;
  REQUIRE(next_prefix(m, u) == 64);
  // Rays that never stop (all marched samples used): no prefix saves anything.
  REQUIRE(next_prefix(std::vector<uint32_t>(64, 40), std::vector<uint32_t>(64, 40)) == 0);
  REQUIRE(next_prefix({}, {}) == 0);
}

TEST_CASE("occupancy grid never prunes an occupied cell of a synthetic scene", "[nerf]") {
  gpu::Context& ctx = gpu::default_context();
  Config c = small_config();
  c.aabb_scale = 2;  // two cascades
  Model m = Model::create(c);
  GpuField f(ctx, m);
  const uint32_t R = c.occ_res;
  auto density = [](const Vec3& p) { return sphere_scene_inside(p) ? 50.f : 0.f; };
  for (uint32_t it = 0; it < 24; ++it) {
    // Later updates see an empty scene part of the time: EMA must keep occupied
    // cells. From update 12 on, instant-ngp's sparse set (a cell left out only decays).
    bool empty_pass = it >= 4 && it % 2 == 1, all = it < 12;
    f.occupancy_update_with(
        empty_pass ? std::function<float(const Vec3&)>([](const Vec3&) { return 0.f; }) : density, it + 1,
        all);
    const Model& mm = f.model();
    uint32_t pruned_inside = 0, kept_far = 0, inside = 0;
    double sum = 0;
    for (float v : mm.occ_density) sum += v;
    float thr = std::min(0.01f, float(sum / mm.occ_density.size()));
    for (uint32_t casc = 0; casc < c.cascades(); ++casc)
      for (uint32_t z = 0; z < R; ++z)
        for (uint32_t y = 0; y < R; ++y)
          for (uint32_t x = 0; x < R; ++x) {
            uint32_t idx = casc * R * R * R + x + y * R + z * R * R;
            bool bit = (mm.occ_bits[idx >> 5] >> (idx & 31)) & 1;
            REQUIRE(bit == (mm.occ_density[idx] > thr));
            float side = float(1u << casc);
            // Cell fully inside a sphere: all corners inside.
            bool all_in = true, far = true;
            for (int k = 0; k < 8; ++k) {
              Vec3 p = {((x + (k & 1)) / float(R) - 0.5f) * side + 0.5f,
                        ((y + ((k >> 1) & 1)) / float(R) - 0.5f) * side + 0.5f,
                        ((z + ((k >> 2) & 1)) / float(R) - 0.5f) * side + 0.5f};
              all_in = all_in && sphere_scene_inside(p);
              far = far && !sphere_scene_inside(p, 2.f * side / R);
            }
            if (all_in) {
              ++inside;
              pruned_inside += !bit;
            }
            kept_far += far && bit;
          }
    INFO("update " << it << (all ? " (every cell)" : " (sparse)"));
    REQUIRE(inside > 100);
    REQUIRE(pruned_inside == 0);
    REQUIRE(kept_far == 0);  // empty space is pruned (the test could fail)
  }
}

TEST_CASE("a sparse occupancy update decays the cells it leaves out and refreshes the occupied ones",
          "[nerf]") {
  gpu::Context& ctx = gpu::default_context();
  Config c = small_config();  // 32^3 cells
  Model m = Model::create(c);
  GpuField f(ctx, m);
  // A box of 8^3 whole cells.
  auto density = [](const Vec3& p) {
    auto in = [](float v) { return v >= 0.375f && v < 0.625f; };
    return in(p[0]) && in(p[1]) && in(p[2]) ? 50.f : 0.f;
  };
  f.occupancy_update_with(density, 1);
  const std::vector<float> before = f.model().occ_density;
  const std::vector<uint32_t> bits = f.model().occ_bits;
  uint32_t occupied = 0;
  for (size_t i = 0; i < before.size(); ++i) occupied += (bits[i >> 5] >> (i & 31)) & 1;
  REQUIRE(occupied == 512);
  // Empty scene: every cell only decays, drawn or not.
  f.occupancy_update_with([](const Vec3&) { return 0.f; }, 2, false);
  for (size_t i = 0; i < before.size(); ++i) REQUIRE(f.model().occ_density[i] == before[i] * 0.95f);
  // The box again. A quarter of the slots tries up to 10 cells for an
  // occupied one (1.6 % of them here), so each box cell is drawn about 2.6
  // times and some 93 % get a fresh sample; uniform draws alone would
  // refresh 22 %.
  f.occupancy_update_with(density, 3, false);
  uint32_t refreshed = 0;
  for (size_t i = 0; i < before.size(); ++i)
    if ((bits[i >> 5] >> (i & 31)) & 1) refreshed += f.model().occ_density[i] == before[i];
  REQUIRE(refreshed > 0.8 * occupied);
}

TEST_CASE("orbit helpers: look_at aims the camera, occupied cells map to world points", "[nerf]") {
  NerfCamera cam = look_at({3, 0, 1}, {0, 0, 1}, {0, 0, 1}, 100.f, 64, 48);
  // OpenGL axes: -z looks at the target, x right, y up, the eye in the last column.
  REQUIRE(-cam.c2w[2] == Approx(-1.f));
  REQUIRE(cam.c2w[10] == Approx(0.f).margin(1e-6));
  REQUIRE(cam.c2w[9] == Approx(1.f));  // camera y is world z
  REQUIRE(cam.c2w[4] == Approx(1.f));  // camera x (right) is world +y when looking down -x with z up
  REQUIRE(cam.c2w[3] == 3.f);
  REQUIRE(cam.cx == 32.f);
  REQUIRE(cam.cy == 24.f);
  REQUIRE_THROWS_AS(look_at({0, 0, 1}, {0, 0, 0}, {0, 0, 1}, 100.f, 8, 8), Error);  // looking along up

  Config c = small_config();
  c.aabb_scale = 2;  // two cascades
  Model m = Model::create(c);
  std::fill(m.occ_bits.begin(), m.occ_bits.end(), 0u);
  const uint32_t R = c.occ_res, per = R * R * R;
  auto set = [&](uint32_t idx) { m.occ_bits[idx >> 5] |= 1u << (idx & 31); };
  set(0 + 0 * R + 0 * R * R);                    // cascade 0, the corner cell at grid (0, 0, 0)
  set(per + R / 2 + R / 2 * R + R / 2 * R * R);  // cascade 1's middle: inside cascade 0, left out
  set(per + 0);                                  // cascade 1's corner, outside cascade 0
  m.world_to_grid.s = 0.5f;
  m.world_to_grid.t = {0.5f, 0.5f, 0.5f};
  auto pts = occupied_world_points(m);
  REQUIRE(pts.size() == 2);
  const float h = 0.5f / float(R);  // half a cascade-0 cell, grid units
  for (int a = 0; a < 3; ++a) {
    REQUIRE(pts[0][a] == Approx((h - 0.5f) / 0.5f));     // grid h -> world (h - 0.5) / s
    REQUIRE(pts[1][a] == Approx((2 * h - 1.f) / 0.5f));  // cascade 1 spans [-0.5, 1.5]
  }
}

TEST_CASE("the .pxnerf model round-trips and bad files raise px::Error", "[nerf]") {
  Model m = test_model(9);
  m.step = 77;
  m.occ_bits[3] = 0x12345678u;
  m.world_to_grid.s = 0.07f;
  m.world_to_grid.R = {0, -1, 0, 1, 0, 0, 0, 0, 1};
  m.world_to_grid.t = {0.4f, 0.6f, 0.1f};
  auto dir = test::scratch("nerf-model");
  auto path = dir / "m.pxnerf";
  m.save(path);
  Model r = Model::load(path);
  REQUIRE(r.step == 77);
  REQUIRE(r.world_to_grid.s == 0.07f);
  REQUIRE(r.world_to_grid.R == m.world_to_grid.R);
  REQUIRE(r.world_to_grid.t == m.world_to_grid.t);
  REQUIRE(r.config.log2_table == m.config.log2_table);
  REQUIRE(r.params == m.params);
  REQUIRE(r.occ_density == m.occ_density);
  REQUIRE(r.occ_bits == m.occ_bits);
  std::vector<uint8_t> bytes = read_file(path);
  auto write = [&](const std::vector<uint8_t>& b) {
    std::ofstream(dir / "bad.pxnerf", std::ios::binary)
        .write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
    return dir / "bad.pxnerf";
  };
  REQUIRE_THROWS_AS(Model::load(write(std::vector<uint8_t>(bytes.begin(), bytes.begin() + 40))), Error);
  REQUIRE_THROWS_AS(Model::load(write(std::vector<uint8_t>(bytes.begin(), bytes.end() - 4))), Error);
  auto bad = bytes;
  bad[0] = 'X';
  REQUIRE_THROWS_WITH(Model::load(write(bad)), Catch::Contains("magic"));
  bad = bytes;
  bad[8] = 9;
  REQUIRE_THROWS_WITH(Model::load(write(bad)), Catch::Contains("version"));
  bad = bytes;
  bad[bytes.size() / 2] ^= 0x40;
  REQUIRE_THROWS_WITH(Model::load(write(bad)), Catch::Contains("checksum"));
  bad = bytes;
  bad[72] = bad[73] = bad[74] = bad[75] = 0;  // world_to_grid scale 0
  REQUIRE_THROWS_WITH(Model::load(write(bad)), Catch::Contains("world_to_grid"));
  REQUIRE_THROWS_AS(Model::load(dir / "missing.pxnerf"), Error);
  // Version 1 (a 72-byte header without world_to_grid) loads with the
  // transforms.json default, 0.33 and 0.5.
  std::vector<uint8_t> v1(bytes.begin(), bytes.begin() + 72);
  v1.insert(v1.end(), bytes.begin() + 128, bytes.end());
  v1[8] = 1, v1[12] = 72;
  Model o = Model::load(write(v1));
  REQUIRE(o.params == m.params);
  REQUIRE(o.world_to_grid.s == 0.33f);
  REQUIRE(o.world_to_grid.t == Vec3{0.5f, 0.5f, 0.5f});
  std::filesystem::remove_all(dir);
}

// Training options for the small test scenes: samples per batch and ray counts.
static TrainOptions small_batch(uint32_t target, uint32_t initial_rays, uint32_t max_rays) {
  TrainOptions o;
  o.target_samples = target;
  o.initial_rays = initial_rays;
  o.max_rays = max_rays;
  return o;
}

TEST_CASE("training fits a small synthetic scene; deterministic reruns are bit-identical", "[nerf][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = make_sphere_scene(24, 32);
  TrainOptions o = small_batch(1u << 13, 512, 4096);
  o.deterministic = ctx.features().int64_atomics;
  o.ema_decay = 0;  // the threshold scores the trained weights: this early the EMA lags them (tested below)
  Config c = small_config();
  Timer t;
  GpuField f(ctx, Model::create(c));
  f.set_data(d, o);
  StepStats st;
  const int steps = 150;
  for (int i = 0; i < steps; ++i) st = f.step();
  double secs = t.seconds();
  NerfCamera held = look_at_camera({0.5f + 0.9f, 0.5f - 0.6f, 0.5f + 0.5f}, 32, 32, 0.9f);
  ImageF gt = render_sphere_scene(held, {1, 1, 1});
  ImageF im = f.render(held, {1, 1, 1});
  double p = learn::psnr(im, gt);
  WARN("synthetic fit: " << steps << " steps in " << secs << " s, last loss " << st.loss << ", " << st.rays
                         << " rays, " << st.marched << " marched, " << st.samples
                         << " samples, held-out PSNR " << p << " dB");
  // Compaction: rays stop in the opaque sphere, so fewer samples are trained
  // than marched, and the ray count adapts the trained ones to the target.
  REQUIRE(st.samples < st.marched);
  REQUIRE(st.samples > o.target_samples / 2);
  REQUIRE(st.samples <= o.target_samples + o.target_samples / 4);
  REQUIRE(p > 22.0);
  // Opacity (nerf render --alpha): over black plus (1 - opacity) white is the
  // render over white; the opaque sphere and the empty corners give both ends.
  ImageF a;
  const ImageF black = f.render(held, {0, 0, 0}, nullptr, &a);
  float worst = 0, amin = 1, amax = 0;
  for (int y = 0; y < im.height(); ++y)
    for (int x = 0; x < im.width(); ++x) {
      amin = std::min(amin, a.at(x, y)), amax = std::max(amax, a.at(x, y));
      for (int k = 0; k < 3; ++k)
        worst = std::max(worst, std::abs(black.at(x, y, k) + 1 - a.at(x, y) - im.at(x, y, k)));
    }
  REQUIRE(worst < 1e-5f);
  REQUIRE(amax > 0.99f);
  REQUIRE(amin < 0.01f);
  // Rendering in two phases is the one-pass render, bit for bit: with a
  // 3-sample prefix most rays go on to the second phase, with 256 every ray
  // ends in the first (the ones that stop keep their last T for the background).
  for (int prefix : {0, 3, 256}) {
    TrainOptions q = o;
    q.infer_prefix = prefix;
    GpuField g(ctx, f.sync());
    g.set_data(d, q);
    const ImageF v = g.render(held, {1, 1, 1});
    INFO("infer_prefix " << prefix);
    REQUIRE(std::memcmp(v.data(), im.data(), im.size() * 4) == 0);
  }
  if (o.deterministic) {
    o.occ_interval = 4;   // the reruns cover occupancy updates too
    o.ema_decay = 0.95f;  // and the EMA, so the checkpoint must carry the trained weights
    GpuField g(ctx, Model::create(c));
    g.set_data(d, o);
    for (int i = 0; i < 10; ++i) g.step();
    GpuField h(ctx, Model::create(c));
    h.set_data(d, o);
    for (int i = 0; i < 10; ++i) h.step();
    const Model& a = g.sync();
    const Model& b = h.sync();
    REQUIRE(std::memcmp(a.params.data(), b.params.data(), a.params.size() * 4) == 0);
    REQUIRE(a.occ_bits == b.occ_bits);
    // Two-phase density inference is exact: one pass over every marched
    // sample, or a 3-sample prefix (most rays go on to the second phase),
    // trains the same samples as the default prefix, bit for bit.
    for (uint32_t prefix : {0u, 3u}) {
      TrainOptions q = o;
      q.infer_prefix = prefix;
      GpuField x(ctx, Model::create(c));
      x.set_data(d, q);
      for (int i = 0; i < 10; ++i) x.step();
      INFO("infer_prefix " << prefix);
      REQUIRE(std::memcmp(a.params.data(), x.sync().params.data(), a.params.size() * 4) == 0);
    }
    // A checkpoint at step 6 (model + optimizer state), resumed in a new
    // field, ends bit-identical to the uninterrupted run.
    auto dir = test::scratch("nerf-resume");
    std::filesystem::create_directories(dir);
    GpuField k(ctx, Model::create(c));
    k.set_data(d, o);
    for (int i = 0; i < 6; ++i) k.step();
    k.sync().save(dir / "checkpoint.pxnerf");
    k.save_state(dir / "checkpoint_adam.bin");
    GpuField r(ctx, Model::load(dir / "checkpoint.pxnerf"));
    r.set_data(d, o);
    r.load_state(dir / "checkpoint_adam.bin");
    for (int i = 0; i < 4; ++i) r.step();
    const Model& e = r.sync();
    REQUIRE(e.step == 10);
    REQUIRE(std::memcmp(a.params.data(), e.params.data(), a.params.size() * 4) == 0);
    REQUIRE(a.occ_bits == e.occ_bits);
    // The state holds each grid float's own Adam step count (u16 after the
    // trained weights): at most the 6 steps, all of them for entries every
    // step reached, fewer for entries only some steps did.
    {
      auto st = read_file(dir / "checkpoint_adam.bin");
      const size_t n = a.params.size(), gf = grid_floats(a.grid);
      REQUIRE(std::memcmp(st.data(), "PXNADAM2", 8) == 0);
      REQUIRE(st.size() == 32 + 12 * n + 2 * gf);
      std::vector<uint16_t> k(gf);
      std::memcpy(k.data(), st.data() + 32 + 12 * n, 2 * gf);
      size_t all = 0, some = 0;
      for (uint16_t x : k) {
        REQUIRE(x <= 6);
        all += x == 6;
        some += x > 0 && x < 6;
      }
      REQUIRE(all > 0);
      REQUIRE(some > 0);
      // A v1 file (no counts) still loads; a cut one is refused naming the size.
      auto v1 = st;
      std::memcpy(v1.data(), "PXNADAM1", 8);
      v1.resize(32 + 12 * n);
      std::ofstream(dir / "v1.bin", std::ios::binary)
          .write(reinterpret_cast<const char*>(v1.data()), std::streamsize(v1.size()));
      GpuField r1(ctx, Model::load(dir / "checkpoint.pxnerf"));
      r1.set_data(d, o);
      REQUIRE_NOTHROW(r1.load_state(dir / "v1.bin"));
      st.resize(st.size() - 2);
      std::ofstream(dir / "cut.bin", std::ios::binary)
          .write(reinterpret_cast<const char*>(st.data()), std::streamsize(st.size()));
      REQUIRE_THROWS_WITH(r1.load_state(dir / "cut.bin"), Catch::Contains("size:"));
    }
    // A state from another step is refused, naming the field.
    GpuField w(ctx, Model::create(c));
    w.set_data(d, o);
    REQUIRE_THROWS_WITH(w.load_state(dir / "checkpoint_adam.bin"), Catch::Contains("step:"));
    std::filesystem::remove_all(dir);
  }
}

TEST_CASE("profile one training step", "[.profile]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = make_sphere_scene(8, 32);
  TrainOptions o = small_batch(1u << 13, 512, TrainOptions{}.max_rays);
  GpuField f(ctx, Model::create(small_config()));
  f.set_data(d, o);
  for (int i = 0; i < 18; ++i) {
    Timer t;
    StepStats st = f.step();
    std::string line;
    for (auto& [k, v] : f.timings()) line += k + " " + std::to_string(v) + " ";
    WARN("step " << i << " wall " << t.ms() << " ms, rays " << st.rays << " samples " << st.samples << ": "
                 << line);
  }
}

TEST_CASE("fp16 grid storage: training follows the fp32 run within half precision", "[nerf][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = make_sphere_scene(16, 32);
  TrainOptions o = small_batch(1u << 12, 256, 2048);
  o.deterministic = ctx.features().int64_atomics;  // only the storage differs
  o.ema_decay = 0;
  Model m = test_model(5);
  GpuField f(ctx, m), h(ctx, m);
  f.set_data(d, o);
  o.half_grid = true;
  h.set_data(d, o);
  StepStats a = f.step(), b = h.step();
  REQUIRE(a.rays == b.rays);
  // Grid features of order 1 round to ~5e-4 relative; the loss moves less.
  REQUIRE(b.loss == Approx(a.loss).epsilon(2e-3));
  for (int i = 0; i < 40; ++i) a = f.step(), b = h.step();
  WARN("fp16 grid: loss after 41 steps " << b.loss << " (fp32 " << a.loss << ")");
  REQUIRE(std::isfinite(b.loss));
  REQUIRE(b.loss == Approx(a.loss).epsilon(0.1));
  // The copy is really what training reads: the runs part ways.
  const Model &mf = f.sync(), &mh = h.sync();
  REQUIRE(std::memcmp(mf.params.data(), mh.params.data(), mf.params.size() * 4) != 0);
}

TEST_CASE("a COLMAP scene in any world is normalised into the grid and trains", "[nerf][train]") {
  gpu::Context& ctx = gpu::default_context();
  // The sphere scene (built in grid space) written as a COLMAP model in a
  // world 9x larger, turned and far from the origin.
  Dataset g = make_sphere_scene(24, 32);
  const Eigen::Matrix3d Q =
      Eigen::AngleAxisd(1.1, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
  const Eigen::Vector3d C(30, -4, 12);
  const double k = 9;
  auto to_world = [&](const float c2w[12]) {
    Eigen::Matrix4d gl = Eigen::Matrix4d::Identity();
    for (int r = 0; r < 3; ++r)
      for (int j = 0; j < 4; ++j) gl(r, j) = c2w[4 * r + j];
    gl.block<3, 3>(0, 0) = Q * gl.block<3, 3>(0, 0);
    gl.block<3, 1>(0, 3) = k * (Q * (gl.block<3, 1>(0, 3) - Eigen::Vector3d::Constant(0.5))) + C;
    return gl;
  };
  auto dir = test::scratch("nerf-colmap-world");
  std::filesystem::create_directories(dir / "images");
  io::CameraSet set;
  const NerfCamera& c0 = g.cameras[0];
  set.intrinsics.push_back({int(c0.width), int(c0.height), c0.fx, c0.fy, c0.cx, c0.cy, {}});
  for (size_t i = 0; i < g.cameras.size(); ++i) {
    const NerfCamera& c = g.cameras[i];
    io::CameraView v;
    v.name = strf("v_%02zu.png", i);
    v.id = int(i) + 1;
    v.c2w = io::opengl_to_opencv(to_world(c.c2w));
    set.views.push_back(v);
    ImageU8 im(int(c.width), int(c.height), 4);
    for (uint32_t p = 0; p < c.width * c.height; ++p)
      for (int ch = 0; ch < 4; ++ch)
        im.data()[4 * p + ch] = uint8_t(g.pixels[c.image_offset + p] >> (8 * ch));
    io::write_png((dir / "images" / v.name).string(), im);
  }
  io::write_colmap_text((dir / "sparse" / "0").string(), set);

  Dataset d = load_dataset(dir.string(), "");
  REQUIRE(d.cameras.size() == 24);
  CHECK(d.aabb_scale == 16);  // COLMAP's default; the test trains in the unit cube
  TrainOptions o = small_batch(1u << 13, 512, 4096);
  o.ema_decay = 0;
  GpuField f(ctx, Model::create(small_config()));
  f.set_data(d, o);
  for (int i = 0; i < 150; ++i) f.step();
  // A held-out camera of the grid-space scene, through the COLMAP world into this grid.
  Dataset held;
  held.cameras.push_back(look_at_camera({0.5f + 0.9f, 0.5f - 0.6f, 0.5f + 0.5f}, 32, 32, 0.9f));
  ImageF gt = render_sphere_scene(held.cameras[0], {1, 1, 1});
  Eigen::Matrix4d w = to_world(held.cameras[0].c2w);
  for (int r = 0; r < 3; ++r)
    for (int j = 0; j < 4; ++j) held.cameras[0].c2w[4 * r + j] = float(w(r, j));
  held.world_to_grid = {1.f, {1, 0, 0, 0, 1, 0, 0, 0, 1}, {0, 0, 0}};  // the cameras are now in the world
  move_to(held, d.world_to_grid);
  double p = learn::psnr(f.render(held.cameras[0], {1, 1, 1}), gt);
  WARN("COLMAP-world fit: held-out PSNR " << p << " dB");
  REQUIRE(p > 20.0);
  std::filesystem::remove_all(dir);
}

TEST_CASE("the inference weights are the debiased EMA of the trained ones", "[nerf][train]") {
  gpu::Context& ctx = gpu::default_context();
  Dataset d = make_sphere_scene(8, 16);
  TrainOptions o = small_batch(1u << 11, 256, 1024);
  GpuField f(ctx, Model::create(small_config()));
  f.set_data(d, o);
  const double dec = o.ema_decay;
  std::vector<double> e;
  for (int t = 1; t <= 4; ++t) {
    f.step();
    std::vector<float> p = f.trained_params();
    if (e.empty()) e.assign(p.size(), 0.0);
    const double a = dec * (1 - std::pow(dec, t - 1)), b = 1 - dec, c = 1 / (1 - std::pow(dec, t));
    for (size_t i = 0; i < p.size(); ++i) e[i] = (e[i] * a + p[i] * b) * c;
    const Model& m = f.sync();
    double worst = 0, lag = 0;
    for (size_t i = 0; i < p.size(); ++i) {
      worst = std::max(worst, std::abs(m.params[i] - e[i]) / (1e-3 + std::abs(e[i])));
      lag = std::max(lag, double(std::abs(m.params[i] - p[i])) / (1e-3 + std::abs(p[i])));
    }
    INFO("step " << t);
    REQUIRE(worst < 1e-5);
    // Step 1's EMA is the weights themselves (up to rounding); later ones lag them.
    if (t == 1) REQUIRE(lag < 1e-5);
    else REQUIRE(lag > 1e-3);
  }
}
