#include "scene/renderer.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/kernel.h"
#include "gpu/stream.h"
#include "scene/distortion.h"
#include "scene/scene_interface.h"

namespace px::scene {
namespace {

constexpr float kZNear = 0.01f;
constexpr size_t kBatch = 16;  // views per submit

template <class T>
gpu::Buffer upload(gpu::Context& ctx, const std::vector<T>& v) {
  gpu::Buffer b(ctx, std::max<uint64_t>(16, v.size() * sizeof(T)));
  if (!v.empty()) b.upload(v);
  return b;
}

void put_rows(float* dst, const Eigen::Matrix4d& m) {
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) dst[r * 4 + c] = float(m(r, c));
}

}  // namespace

Renderer::Renderer(gpu::Context& ctx, const Scene& sc) : ctx_(ctx), scene_(sc) {
  std::vector<float> verts;
  std::vector<uint32_t> tris;
  uint32_t base = 0;
  for (size_t o = 0; o < sc.objects.size(); ++o) {
    const Object& ob = sc.objects[o];
    for (const Vertex& v : ob.vertices)
      verts.insert(verts.end(), {v.p.x(), v.p.y(), v.p.z(), v.uv.x(), v.n.x(), v.n.y(), v.n.z(), v.uv.y()});
    for (size_t t = 0; t * 3 < ob.indices.size(); ++t) {
      uint32_t mat = uint32_t(ob.tri_material.empty() ? ob.material : ob.tri_material[t]);
      tris.insert(tris.end(), {base + ob.indices[3 * t], base + ob.indices[3 * t + 1],
                               base + ob.indices[3 * t + 2], (mat << 16) | uint32_t(o + 1)});
    }
    base += uint32_t(ob.vertices.size());
  }
  ntris_ = tris.size() / 4;
  if (ntris_ == 0) throw Error(sc.source + ": objects: no triangles");
  std::vector<uint32_t> mats;
  for (const Material& m : sc.materials) {
    auto f = [](float x) { return std::bit_cast<uint32_t>(x); };
    float scale = m.scale;
    mats.insert(mats.end(), {f(m.color.x()), f(m.color.y()), f(m.color.z()), 0, f(m.color2.x()),
                             f(m.color2.y()), f(m.color2.z()), 0, f(scale), f(m.detail), 0, 0,
                             uint32_t(m.type), uint32_t(std::max(m.texture, 0)), 0, 0});
  }
  std::vector<uint32_t> info, texels;
  for (const ImageU8& t : sc.textures) {
    info.insert(info.end(), {uint32_t(texels.size()), uint32_t(t.width()), uint32_t(t.height()), 0});
    for (int y = 0; y < t.height(); ++y)
      for (int x = 0; x < t.width(); ++x) {
        const uint8_t* p = &t.at(x, y, 0);
        texels.push_back(uint32_t(p[0]) | uint32_t(p[1]) << 8 | uint32_t(p[2]) << 16 | uint32_t(p[3]) << 24);
      }
  }
  std::vector<float> env(4 * (4 + 2 * PX_SCENE_MAX_LIGHTS), 0.f);
  env[0] = sc.ambient.x(), env[1] = sc.ambient.y(), env[2] = sc.ambient.z();
  env[4] = sc.background.color.x(), env[5] = sc.background.color.y(), env[6] = sc.background.color.z();
  env[7] = float(int(sc.background.type));
  env[8] = sc.background.color2.x(), env[9] = sc.background.color2.y(), env[10] = sc.background.color2.z();
  env[11] = float(std::min<size_t>(sc.lights.size(), PX_SCENE_MAX_LIGHTS));
  for (size_t i = 0; i < sc.lights.size() && i < PX_SCENE_MAX_LIGHTS; ++i) {
    float* l = &env[12 + 8 * i];
    l[0] = sc.lights[i].direction.x(), l[1] = sc.lights[i].direction.y(), l[2] = sc.lights[i].direction.z();
    l[4] = sc.lights[i].color.x(), l[5] = sc.lights[i].color.y(), l[6] = sc.lights[i].color.z();
  }
  verts_ = upload(ctx, verts);
  tris_ = upload(ctx, tris);
  materials_ = upload(ctx, mats);
  tex_info_ = upload(ctx, info);
  texels_ = upload(ctx, texels);
  env_ = upload(ctx, env);
  set_projector(sc.projector);
}

Renderer::~Renderer() = default;

void Renderer::set_projector(const std::optional<Projector>& p) {
  gpu::Buffer pattern(ctx_, 16);
  std::vector<float> color(4, 0.f);
  if (p) {
    const io::Intrinsics& k = p->intrinsics;
    if (k.width < 1 || k.height < 1 || k.fx <= 0 || k.fy <= 0)
      throw Error("projector: intrinsics: empty or invalid");
    if (k.dist.any()) throw Error("projector: intrinsics: the projector is distortion-free");
    if (!p->pattern.empty()) {
      if (p->pattern.channels() != 1 || p->pattern.width() != k.width || p->pattern.height() != k.height)
        throw Error(strf("projector: pattern: expected %dx%d x 1 channel, got %dx%d x %d", k.width, k.height,
                         p->pattern.width(), p->pattern.height(), p->pattern.channels()));
      pattern = gpu::Buffer(ctx_, p->pattern.size() * 4);
      pattern.upload(std::span<const float>(p->pattern.data(), p->pattern.size()));
    }
    color = {p->color.x(), p->color.y(), p->color.z(), 0.f};
  }
  env_.upload(color, 4 * (3 + 2 * PX_SCENE_MAX_LIGHTS));
  pattern_ = std::move(pattern);  // only once valid, so a refused projector changes nothing
  projector_ = p;
}

std::vector<ViewImages> Renderer::render(const io::Intrinsics& k, const std::vector<Eigen::Matrix4d>& c2w,
                                         int ss) {
  if (ss <= 0) ss = scene_.supersample | 1;
  if (ss != 1 && ss != 3 && ss != 5) throw Error(strf("supersample: %d is not 1, 3 or 5", ss));
  if (k.width < 1 || k.height < 1) throw Error("render: empty image size");
  const int w = k.width, h = k.height;
  // Raster camera: ss x the output grid; with distortion, a pinhole covering
  // every undistorted ray of the output image.
  shaderio::ViewParams base{};
  base.k[0] = float(k.fx), base.k[1] = float(k.fy), base.k[2] = float(k.cx), base.k[3] = float(k.cy);
  base.dist[0] = float(k.dist.k1), base.dist[1] = float(k.dist.k2), base.dist[2] = float(k.dist.p1);
  base.dist[3] = float(k.dist.p2);
  base.misc[0] = float(k.dist.k3), base.misc[1] = kZNear;
  base.opts[0] = uint32_t(ss), base.opts[1] = k.dist.any() ? 1u : 0u;
  uint32_t rw = uint32_t(w * ss), rh = uint32_t(h * ss);
  base.rk[0] = float(k.fx * ss), base.rk[1] = float(k.fy * ss), base.rk[2] = float(k.cx * ss),
  base.rk[3] = float(k.cy * ss);
  if (k.dist.any()) {
    double x0 = 1e30, x1 = -1e30, y0 = 1e30, y1 = -1e30;
    auto add = [&](double u, double v) {
      Eigen::Vector2d x = undistort({(u - k.cx) / k.fx, (v - k.cy) / k.fy}, k.dist);
      x0 = std::min(x0, x.x()), x1 = std::max(x1, x.x()), y0 = std::min(y0, x.y()), y1 = std::max(y1, x.y());
    };
    for (int i = 0; i <= 64; ++i) {
      double s = i / 64.0;
      add(s * w, 0), add(s * w, h), add(0, s * h), add(w, s * h);
    }
    double fx = k.fx * ss, fy = k.fy * ss;
    double mx = std::min((x1 - x0) * fx, 4.0 * w * ss), my = std::min((y1 - y0) * fy, 4.0 * h * ss);
    rw = uint32_t(std::ceil(mx)) + 4, rh = uint32_t(std::ceil(my)) + 4;
    base.rk[2] = float(-x0 * fx + 2), base.rk[3] = float(-y0 * fy + 2);
  }
  base.size[0] = uint32_t(w), base.size[1] = uint32_t(h), base.size[2] = rw, base.size[3] = rh;

  // The projector's view: a pinhole rastered at its pattern pixels.
  shaderio::ViewParams proj{};
  uint64_t np = 1;
  if (projector_) {
    const io::Intrinsics& pk = projector_->intrinsics;
    for (float* q : {proj.k, proj.rk})
      q[0] = float(pk.fx), q[1] = float(pk.fy), q[2] = float(pk.cx), q[3] = float(pk.cy);
    proj.misc[1] = kZNear;
    proj.size[0] = proj.size[2] = uint32_t(pk.width), proj.size[1] = proj.size[3] = uint32_t(pk.height);
    proj.opts[0] = 1, proj.opts[2] = projector_->pattern.empty() ? 0u : 1u;
    put_rows(proj.c2w, projector_->c2w);
    put_rows(proj.w2c, projector_->c2w.inverse());
    np = uint64_t(pk.width) * pk.height;
  }
  gpu::Buffer pzbuf(ctx_, np * 4), pidbuf(ctx_, np * 4);

  auto kr = ctx_.kernel(shaderio::kRaster);
  auto ks = ctx_.kernel(shaderio::kResolve);
  const uint64_t npx = uint64_t(w) * h, nr = uint64_t(rw) * rh;
  std::vector<ViewImages> out;
  gpu_ms_ = raster_ms_ = resolve_ms_ = 0;
  for (size_t first = 0; first < c2w.size(); first += kBatch) {
    size_t n = std::min(kBatch, c2w.size() - first);
    std::vector<shaderio::ViewParams> vps(n, base);
    for (size_t i = 0; i < n; ++i) {
      put_rows(vps[i].c2w, c2w[first + i]);
      put_rows(vps[i].w2c, c2w[first + i].inverse());
    }
    if (projector_) vps.push_back(proj);
    gpu::Buffer views(ctx_, vps.size() * sizeof(shaderio::ViewParams));
    views.upload(vps);
    gpu::Buffer zbuf(ctx_, nr * 4), idbuf(ctx_, nr * 4);
    gpu::Buffer color(ctx_, n * npx * 16, gpu::Memory::device), geom(ctx_, n * npx * 16),
        inst(ctx_, n * npx * 4);
    gpu::Stream s(ctx_);
    if (projector_) {  // its triangle ids, for shadows
      s.stage("raster");
      s.fill(pzbuf, 0x7f800000u);
      s.fill(pidbuf, PX_SCENE_NO_TRI);
      shaderio::RasterPush rp{.verts = verts_.address(),
                              .tris = tris_.address(),
                              .views = views.address(),
                              .zbuf = pzbuf.address(),
                              .idbuf = pidbuf.address(),
                              .ntris = uint32_t(ntris_),
                              .view = uint32_t(n),
                              .pass = 0};
      s.dispatch(kr, ntris_, {}, rp);
      rp.pass = 1;
      s.dispatch(kr, ntris_, {}, rp);
    }
    for (size_t i = 0; i < n; ++i) {
      s.stage("raster");
      s.fill(zbuf, 0x7f800000u);
      s.fill(idbuf, PX_SCENE_NO_TRI);
      shaderio::RasterPush rp{.verts = verts_.address(),
                              .tris = tris_.address(),
                              .views = views.address(),
                              .zbuf = zbuf.address(),
                              .idbuf = idbuf.address(),
                              .ntris = uint32_t(ntris_),
                              .view = uint32_t(i),
                              .pass = 0};
      s.dispatch(kr, ntris_, {}, rp);
      rp.pass = 1;
      s.dispatch(kr, ntris_, {}, rp);
      s.stage("resolve");
      s.dispatch(ks, gpu::Extent{uint32_t(w), uint32_t(h)}, {},
                 shaderio::ResolvePush{.verts = verts_.address(),
                                       .tris = tris_.address(),
                                       .views = views.address(),
                                       .zbuf = zbuf.address(),
                                       .idbuf = idbuf.address(),
                                       .materials = materials_.address(),
                                       .tex_info = tex_info_.address(),
                                       .texels = texels_.address(),
                                       .env = env_.address(),
                                       .color = color.address(i * npx * 16),
                                       .geom = geom.address(i * npx * 16),
                                       .inst = inst.address(i * npx * 4),
                                       .pidbuf = pidbuf.address(),
                                       .pattern = pattern_.address(),
                                       .view = uint32_t(i),
                                       .projector = projector_ ? uint32_t(n) : PX_SCENE_NO_PROJECTOR});
    }
    s.submit_and_wait();
    gpu_ms_ += s.total_ms();
    for (auto& [name, ms] : s.timings()) (name == "raster" ? raster_ms_ : resolve_ms_) += ms;
    auto cv = color.download<float>(n * npx * 4);
    auto gv = geom.download<float>(n * npx * 4);
    auto iv = inst.download<uint32_t>(n * npx);
    for (size_t i = 0; i < n; ++i) {
      ViewImages v{ImageF(w, h, 4), ImageF(w, h, 1), ImageF(w, h, 3), ImageU16(w, h, 1)};
      std::memcpy(v.color.data(), cv.data() + i * npx * 4, npx * 16);
      for (uint64_t p = 0; p < npx; ++p) {
        const float* g = &gv[(i * npx + p) * 4];
        v.normal.data()[3 * p] = g[0], v.normal.data()[3 * p + 1] = g[1], v.normal.data()[3 * p + 2] = g[2];
        v.depth.data()[p] = g[3];
        v.instance.data()[p] = uint16_t(iv[i * npx + p]);
      }
      out.push_back(std::move(v));
    }
  }
  log::debug("scene render: %zu views, raster %.1f ms, resolve %.1f ms", c2w.size(), raster_ms_, resolve_ms_);
  return out;
}

}  // namespace px::scene
