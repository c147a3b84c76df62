#include "nerf/tools.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <unordered_map>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"
#include "io/image_io.h"
#include "learn/metrics.h"
#include "nerf/synthetic.h"

namespace px::nerf {

std::vector<Vec3> occupied_world_points(const Model& m) {
  const uint32_t R = m.config.occ_res, per = R * R * R;
  std::vector<Vec3> pts;
  for (uint32_t c = 0; c < m.config.cascades(); ++c)
    for (uint32_t j = 0; j < per; ++j) {
      const uint32_t idx = c * per + j;
      if (!((m.occ_bits[idx >> 5] >> (idx & 31)) & 1)) continue;
      const float side = float(1u << c);
      Vec3 g;
      float ext = 0;  // max-norm distance from the grid centre, in units of this cascade's half side
      for (int a = 0; a < 3; ++a) {
        const uint32_t q = a == 0 ? j % R : a == 1 ? (j / R) % R : j / (R * R);
        g[a] = ((q + 0.5f) / float(R) - 0.5f) * side + 0.5f;
        ext = std::max(ext, std::abs(g[a] - 0.5f) * 2.f / side);
      }
      if (c > 0 && ext < 0.5f) continue;  // the finer cascade covers it
      pts.push_back(m.world_to_grid.to_world(g));
    }
  return pts;
}

NerfCamera look_at(const Vec3& eye, const Vec3& target, const Vec3& up, float fx, uint32_t width,
                   uint32_t height) {
  auto sub = [](const Vec3& a, const Vec3& b) { return Vec3{a[0] - b[0], a[1] - b[1], a[2] - b[2]}; };
  auto cross = [](const Vec3& a, const Vec3& b) {
    return Vec3{a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
  };
  auto unit = [](Vec3 a) {
    const float n = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
    if (!(n > 0)) throw Error("look_at: degenerate view direction");
    return Vec3{a[0] / n, a[1] / n, a[2] / n};
  };
  const Vec3 f = unit(sub(target, eye)), r = unit(cross(f, up)), u = cross(r, f);
  NerfCamera c{};
  // Columns x = right, y = up, z = -forward (OpenGL), then the eye.
  for (int k = 0; k < 3; ++k) {
    c.c2w[4 * k + 0] = r[k];
    c.c2w[4 * k + 1] = u[k];
    c.c2w[4 * k + 2] = -f[k];
    c.c2w[4 * k + 3] = eye[k];
  }
  c.fx = c.fy = fx;
  c.cx = 0.5f * float(width);
  c.cy = 0.5f * float(height);
  c.width = width;
  c.height = height;
  return c;
}

Mesh extract_mesh(GpuField& f, uint32_t res, float threshold) {
  if (res < 2 || res > 1024) throw Error("invalid option --res: must be in [2, 1024]");
  const float s = f.model().config.aabb_scale, lo = 0.5f - 0.5f * s;
  const uint32_t R = res;
  auto pos = [&](uint32_t x, uint32_t y, uint32_t z) {
    return Vec3{lo + s * x / (R - 1), lo + s * y / (R - 1), lo + s * z / (R - 1)};
  };
  std::vector<Vec3> pts;
  pts.reserve(size_t(R) * R * R);
  for (uint32_t z = 0; z < R; ++z)
    for (uint32_t y = 0; y < R; ++y)
      for (uint32_t x = 0; x < R; ++x) pts.push_back(pos(x, y, z));
  std::vector<float> sigma = f.density(pts);
  auto id = [&](uint32_t x, uint32_t y, uint32_t z) {
    return uint64_t(x) + uint64_t(y) * R + uint64_t(z) * R * R;
  };
  Mesh m;
  std::unordered_map<uint64_t, uint32_t> edge_vertex;
  auto vertex = [&](uint64_t a, uint64_t b) {
    if (a > b) std::swap(a, b);
    uint64_t key = a * uint64_t(R) * R * R + b;
    auto it = edge_vertex.find(key);
    if (it != edge_vertex.end()) return it->second;
    float va = sigma[a], vb = sigma[b];
    float t = std::clamp((threshold - va) / (vb - va), 0.f, 1.f);
    Vec3 p;
    for (int k = 0; k < 3; ++k) p[k] = pts[a][k] + t * (pts[b][k] - pts[a][k]);
    uint32_t v = uint32_t(m.vertices.size());
    m.vertices.push_back(p);
    edge_vertex.emplace(key, v);
    return v;
  };
  // Six tetrahedra around the cube diagonal 0-7 (corner bits x, y, z).
  static const int tets[6][4] = {{0, 1, 3, 7}, {0, 3, 2, 7}, {0, 2, 6, 7},
                                 {0, 6, 4, 7}, {0, 4, 5, 7}, {0, 5, 1, 7}};
  for (uint32_t z = 0; z + 1 < R; ++z)
    for (uint32_t y = 0; y + 1 < R; ++y)
      for (uint32_t x = 0; x + 1 < R; ++x) {
        uint64_t c[8];
        int inside_any = 0;
        for (int k = 0; k < 8; ++k) {
          c[k] = id(x + (k & 1), y + ((k >> 1) & 1), z + ((k >> 2) & 1));
          inside_any += sigma[c[k]] > threshold;
        }
        if (inside_any == 0 || inside_any == 8) continue;
        for (auto& t : tets) {
          uint64_t v[4] = {c[t[0]], c[t[1]], c[t[2]], c[t[3]]};
          std::vector<int> in, out;
          for (int k = 0; k < 4; ++k) (sigma[v[k]] > threshold ? in : out).push_back(k);
          if (in.empty() || out.empty()) continue;
          Vec3 cin{0, 0, 0};
          for (int k : in)
            for (int j = 0; j < 3; ++j) cin[j] += pts[v[k]][j] / in.size();
          auto emit = [&](uint32_t a, uint32_t b, uint32_t d) {
            const Vec3 &pa = m.vertices[a], &pb = m.vertices[b], &pd = m.vertices[d];
            float e1[3], e2[3], n[3], w[3];
            for (int j = 0; j < 3; ++j) e1[j] = pb[j] - pa[j], e2[j] = pd[j] - pa[j], w[j] = pa[j] - cin[j];
            n[0] = e1[1] * e2[2] - e1[2] * e2[1];
            n[1] = e1[2] * e2[0] - e1[0] * e2[2];
            n[2] = e1[0] * e2[1] - e1[1] * e2[0];
            // Outward: away from the inside corners.
            if (n[0] * w[0] + n[1] * w[1] + n[2] * w[2] < 0) std::swap(b, d);
            if (a != b && b != d && a != d) m.triangles.push_back({a, b, d});
          };
          if (in.size() == 1 || in.size() == 3) {
            auto& one = in.size() == 1 ? in : out;
            auto& three = in.size() == 1 ? out : in;
            emit(vertex(v[one[0]], v[three[0]]), vertex(v[one[0]], v[three[1]]),
                 vertex(v[one[0]], v[three[2]]));
          } else {
            uint32_t a = vertex(v[in[0]], v[out[0]]), b = vertex(v[in[0]], v[out[1]]);
            uint32_t cc = vertex(v[in[1]], v[out[1]]), d = vertex(v[in[1]], v[out[0]]);
            emit(a, b, cc);
            emit(a, cc, d);
          }
        }
      }
  // Vertex colours: the colour MLP viewed from outside (direction -normal by
  // the density gradient, estimated with central differences of sigma).
  m.colors.resize(m.vertices.size());
  const size_t chunk = 1 << 16;
  const float h = s / (R - 1);
  for (size_t first = 0; first < m.vertices.size(); first += chunk) {
    size_t n = std::min(chunk, m.vertices.size() - first);
    std::vector<Vec3> probe;
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k)
        for (int sgn : {1, -1}) {
          Vec3 p = m.vertices[first + i];
          p[k] += sgn * h;
          probe.push_back(p);
        }
    auto d = f.density(probe);
    std::vector<std::array<float, 8>> smp(n);
    for (size_t i = 0; i < n; ++i) {
      float g[3], len = 0;
      for (int k = 0; k < 3; ++k) {
        g[k] = d[6 * i + 2 * k] - d[6 * i + 2 * k + 1];
        len += g[k] * g[k];
      }
      len = std::sqrt(len) + 1e-12f;
      const Vec3& p = m.vertices[first + i];
      // Gradient points inward (density rises); look along it.
      smp[i] = {p[0], p[1], p[2], 0.f, g[0] / len, g[1] / len, g[2] / len, 0.f};
      if (len < 1e-6f) smp[i][6] = 1.f;
    }
    auto raw = f.forward(smp);
    for (size_t i = 0; i < n; ++i)
      for (int k = 0; k < 3; ++k)
        m.colors[first + i][k] = uint8_t(std::lround(255.f / (1.f + std::exp(-raw[4 * i + 1 + k]))));
  }
  return m;
}

void write_ply(const std::filesystem::path& path, const Mesh& m, const WorldToGrid& w2g) {
  write_atomic(path, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f << "ply\nformat binary_little_endian 1.0\ncomment parallax nerf mesh\nelement vertex "
      << m.vertices.size()
      << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
         "property uchar blue\nelement face "
      << m.triangles.size() << "\nproperty list uchar uint vertex_indices\nend_header\n";
    for (size_t i = 0; i < m.vertices.size(); ++i) {
      Vec3 p = w2g.to_world(m.vertices[i]);
      f.write(reinterpret_cast<const char*>(p.data()), 12);
      f.write(reinterpret_cast<const char*>(m.colors[i].data()), 3);
    }
    for (auto& t : m.triangles) {
      uint8_t n = 3;
      f.write(reinterpret_cast<const char*>(&n), 1);
      f.write(reinterpret_cast<const char*>(t.data()), 12);
    }
    close_checked(f, path.string());
  });
}

double run_demo(const std::string& dataset_dir, const std::filesystem::path& out_dir, int steps) {
  gpu::Context& ctx = gpu::default_context();
  std::filesystem::create_directories(out_dir);
  Config c;
  TrainOptions o;
  o.ema_decay = 0;  // a few steps are all early training, which the EMA lags (docs/architecture.md)
  Dataset train;
  NerfCamera held;
  ImageF gt;
  std::array<float, 3> bg = {1, 1, 1};
  if (dataset_dir.empty()) {
    train = make_sphere_scene(24, 48);
    c.log2_table = 16;
    c.occ_res = 64;
    o.target_samples = 1u << 14;
    held = look_at_camera({0.5f + 0.9f, 0.5f - 0.6f, 0.5f + 0.5f}, 64, 64, 0.9f);
    gt = render_sphere_scene(held, bg);
  } else {
    train = load_dataset(dataset_dir, "train");
    Dataset val = load_dataset(dataset_dir, "val", true);
    c.aabb_scale = train.aabb_scale;
    c.occ_res =
        64;  // the first 20 steps each update the grid: 64^3 cells keep that an eighth of 128^3's cost
    o.target_samples = 1u << 16;
    // The held-out view at half resolution against the 2x2 box-filtered
    // ground truth: after a few steps the occupancy grid has pruned little,
    // so rendering is the stage's main cost.
    const NerfCamera& v = val.cameras[0];
    held = v;
    held.width = v.width / 2, held.height = v.height / 2;
    held.fx = v.fx / 2, held.fy = v.fy / 2, held.cx = v.cx / 2, held.cy = v.cy / 2;
    gt = ImageF(int(held.width), int(held.height), 3);
    for (uint32_t y = 0; y < 2 * held.height; ++y)
      for (uint32_t x = 0; x < 2 * held.width; ++x) {
        uint32_t w = val.pixels[v.image_offset + y * v.width + x];
        float a = float(w >> 24) / 255.f;
        for (int k = 0; k < 3; ++k)
          gt.at(int(x / 2), int(y / 2), k) +=
              0.25f * (float((w >> (8 * k)) & 255) / 255.f * a + bg[k] * (1 - a));
      }
  }
  GpuField f(ctx, Model::create(c));
  f.set_data(train, o);
  for (int i = 0; i < steps; ++i) f.step();
  ImageF im = f.render(held, bg);
  io::write_png((out_dir / "nerf_heldout.png").string(), to_u8(im));
  f.sync().save(out_dir / "nerf.pxnerf");
  return learn::psnr(im, gt);
}

double peak_fma_gflops(gpu::Context& ctx) {
  const uint32_t groups = 512, iters = 4096;
  gpu::Buffer dst(ctx, groups * PX_NERF_FMA_WG * 4);
  auto k = ctx.kernel(shaderio::kFmaPeak);
  double best = 0;
  for (int rep = 0; rep < 3; ++rep) {
    gpu::Stream s(ctx);
    s.stage("fma");
    s.dispatch(k, groups * PX_NERF_FMA_WG, {},
               shaderio::FmaPush{.dst = dst.address(), .iters = iters, .mul = 0.999f, .add = 0.001f});
    Timer t;
    s.submit_and_wait();
    double ms = s.total_ms() > 0 ? s.total_ms() : t.ms();
    double flops = double(groups) * PX_NERF_FMA_WG * iters * 8 * 4 * 2;
    best = std::max(best, flops / (ms * 1e6));
  }
  return best;
}

BenchResult run_bench(gpu::Context& ctx, uint32_t target_samples, int steps, uint32_t log2_table) {
  BenchResult r;
  r.device = ctx.features().name;
  Dataset d = make_sphere_scene(16, 64);
  Config c;
  c.log2_table = log2_table;
  TrainOptions o;
  o.target_samples = target_samples;
  o.initial_rays = std::max<uint32_t>(64, target_samples / 64);
  // Timed in the steady state of the occupancy schedule (an update every 16
  // steps from step 256; before, nearly every step): the run starts at step
  // 255, and the warm-up passes the updates at 256 and 272, so that samples
  // reflect a pruned grid and the timed steps (up to 15) have none.
  Model m = Model::create(c);
  m.step = 255;
  GpuField f(ctx, m);
  f.set_data(d, o);
  for (int i = 0; i < 17; ++i) f.step();
  double samples = 0, rays = 0, ms = 0, fwd_ms = 0, bwd_ms = 0, wgrad_ms = 0;
  std::map<std::string, double> stages;
  for (int i = 0; i < steps; ++i) {
    Timer t;
    StepStats st = f.step();
    ms += t.ms();
    samples += st.samples;
    rays += st.rays;
    for (auto& [k, v] : f.timings()) {
      stages[k] += v / steps;
      if (k == "field_fwd") fwd_ms += v;
      if (k == "field_bwd") bwd_ms += v;
      if (k == "wgrad") wgrad_ms += v;
    }
  }
  r.steps = uint32_t(steps);
  r.samples_per_step = uint32_t(samples / steps);
  r.train_samples_per_s = samples / (ms / 1e3);
  r.train_rays_per_s = rays / (ms / 1e3);
  r.step_ms = ms / steps;
  for (auto& kv : stages) r.stage_ms.push_back(kv);
  // MLP flops per sample: forward 2 * (32*64 + 64*16 + 32*64 + 64*64 + 64*4);
  // backward: the transposed products (same count) + weight gradients (same count).
  const double mlp_fwd = 2.0 * (32 * 64 + 64 * 16 + 32 * 64 + 64 * 64 + 64 * 4);
  r.mlp_gflops_fwd = mlp_fwd * samples / (fwd_ms * 1e6);
  r.mlp_gflops_bwd = 2 * mlp_fwd * samples / ((bwd_ms + wgrad_ms) * 1e6);
  // Rendering.
  NerfCamera cam = look_at_camera({1.6f, 0.2f, 0.9f}, 128, 128, 0.9f);
  Timer t;
  f.render(cam, {1, 1, 1});
  r.render_rays_per_s = 128.0 * 128.0 / t.seconds();
  r.peak_gflops = peak_fma_gflops(ctx);
  double frac = r.mlp_gflops_fwd / std::max(1e-9, r.peak_gflops);
  // The two largest stages by measured share of the step.
  auto sorted = r.stage_ms;
  std::sort(sorted.begin(), sorted.end(), [](auto& a, auto& b) { return a.second > b.second; });
  std::string top;
  for (size_t i = 0; i < std::min<size_t>(2, sorted.size()); ++i)
    top += (i ? ", " : "") + sorted[i].first + " " + std::to_string(int(100 * sorted[i].second / r.step_ms)) +
           "%";
  r.limit =
      frac > 0.5
          ? "FMA throughput (MLP near the microkernel peak)"
          : "memory operations (per-lane loads/stores, hash-grid gathers and atomics), not FMA: " + top +
                " of the step; field_fwd at " + std::to_string(int(frac * 100)) + "% of peak FMA";
  return r;
}

}  // namespace px::nerf
