#include "view/scene.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/probe.h"
#include "gpu/stream.h"
#include "io/cameras.h"
#include "io/points_io.h"
#include "nerf/gpu_field.h"
#include "nerf/nerf.h"
#include "splat/trainer.h"
#include "view/view_interface.h"

namespace px::view {
namespace fs = std::filesystem;

namespace {

uint32_t pack(float r, float g, float b) {
  auto q = [](float v) { return uint32_t(std::clamp(v, 0.f, 1.f) * 255.f + 0.5f); };
  return q(r) | q(g) << 8 | q(b) << 16 | 0xff000000u;
}

// A blue -> green -> yellow -> red ramp for t in [0, 1].
uint32_t ramp(float t) {
  t = std::clamp(t, 0.f, 1.f);
  float r = std::clamp(2 * t - 0.5f, 0.f, 1.f), g = std::clamp(1.5f - std::fabs(2 * t - 1) * 1.5f, 0.f, 1.f);
  float b = std::clamp(1 - 2 * t, 0.f, 1.f);
  return pack(r, g, b);
}

// The PLY header (up to end_header, at most 64 KiB) has the 3DGS properties.
bool is_splat_ply(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail(path, "cannot open");
  std::string head(65536, '\0');
  f.read(head.data(), std::streamsize(head.size()));
  head.resize(size_t(f.gcount()));
  if (head.rfind("ply", 0) != 0) fail(path, "not a PLY file (no 'ply' magic)");
  size_t end = head.find("end_header");
  if (end == std::string::npos) fail(path, "header: no end_header in the first 64 KiB");
  head.resize(end);
  return head.find(" f_dc_0") != std::string::npos && head.find(" opacity") != std::string::npos;
}

// Points along the edges of a camera's frustum (apex at the centre, image
// plane at `depth`), and a tick above the image's top edge to show "up".
void add_frustum(Layer& L, const io::CameraView& v, const io::Intrinsics& k, float depth,
                 const Eigen::Vector3d& origin) {
  Eigen::Matrix3d R = v.c2w.block<3, 3>(0, 0);
  Eigen::Vector3d c = v.c2w.block<3, 1>(0, 3) - origin;
  auto corner = [&](double x, double y) {
    Eigen::Vector3d d((x - k.cx) / k.fx, (y - k.cy) / k.fy, 1.0);
    return Eigen::Vector3d(c + R * d * depth);
  };
  const Eigen::Vector3d q[4] = {corner(0, 0), corner(k.width, 0), corner(k.width, k.height),
                                corner(0, k.height)};
  const Eigen::Vector3d top = corner(0.5 * k.width, -0.25 * k.height);
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> edges;
  for (int i = 0; i < 4; ++i) edges.push_back({c, q[i]}), edges.push_back({q[i], q[(i + 1) % 4]});
  edges.push_back({q[0], top}), edges.push_back({q[1], top});
  const int steps = 48;
  for (auto& [a, b] : edges)
    for (int s = 0; s <= steps; ++s) {
      L.pos.push_back((a + (b - a) * (double(s) / steps)).cast<float>());
      L.rgb.push_back({1.f, 0.55f, 0.1f});
    }
}

// antimatter15 .splat (splat::write_splat's layout): 32 bytes per Gaussian,
// SH degree 0. Opacity 0 or 255 is clamped to a finite logit.
splat::Model read_splat_file(const std::string& path) {
  std::vector<uint8_t> b = read_file(path);
  if (b.empty() || b.size() % 32 != 0)
    fail(path, strf("size: %zu bytes is not a whole number of 32-byte Gaussians", b.size()));
  const size_t n = b.size() / 32;
  splat::Model m;
  m.sh_degree = 0;
  m.resize(n);
  for (size_t i = 0; i < n; ++i) {
    const uint8_t* p = &b[i * 32];
    float f[6];
    std::memcpy(f, p, 24);
    for (int a = 0; a < 3; ++a) {
      if (!std::isfinite(f[a]) || !(f[3 + a] > 0) || !std::isfinite(f[3 + a]))
        fail(path, strf("gaussian %zu: position or scale not finite and positive", i));
      m.means[i * 3 + a] = f[a];
      m.scales[i * 3 + a] = std::log(f[3 + a]);
      m.sh[i * 3 + a] = (p[24 + a] / 255.f - 0.5f) / splat::kSH0;
    }
    const float o = std::clamp(p[27] / 255.f, 1e-4f, 1 - 1e-4f);
    m.opacities[i] = std::log(o / (1 - o));
    for (int a = 0; a < 4; ++a) m.quats[i * 4 + a] = (p[28 + a] - 128.f) / 128.f;
    if (m.quats[i * 4] == 0 && m.quats[i * 4 + 1] == 0 && m.quats[i * 4 + 2] == 0 && m.quats[i * 4 + 3] == 0)
      m.quats[i * 4] = 1;
  }
  return m;
}

splat::Camera to_camera(const io::CameraView& v, const io::Intrinsics& k, const Eigen::Vector3d& origin) {
  splat::Camera cam;
  Eigen::Matrix3d Rt = v.c2w.block<3, 3>(0, 0).transpose();
  Eigen::Vector3d t = -Rt * (v.c2w.block<3, 1>(0, 3) - origin);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) cam.R[r * 3 + c] = float(Rt(r, c));
    cam.t[r] = float(t[r]);
  }
  cam.fx = float(k.fx), cam.fy = float(k.fy), cam.cx = float(k.cx), cam.cy = float(k.cy);
  cam.width = k.width, cam.height = k.height;
  return cam;
}

Layer camera_layer(const std::string& path, const io::CameraSet& set, const Eigen::Vector3d& origin) {
  Layer L;
  L.kind = Layer::Kind::cameras;
  L.name = fs::path(path).filename().string();
  if (set.views.empty()) fail(path, "no cameras");
  // Frustum depth: a fifth of the cameras' spread (or of the points' when one camera).
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(1e300), hi = -lo;
  for (auto& v : set.views)
    lo = lo.cwiseMin(v.c2w.block<3, 1>(0, 3)), hi = hi.cwiseMax(v.c2w.block<3, 1>(0, 3));
  for (auto& p : set.points) lo = lo.cwiseMin(p.xyz), hi = hi.cwiseMax(p.xyz);
  float depth = float(std::max(0.05, 0.1 * (hi - lo).norm()));
  for (auto& v : set.views) {
    const auto& k = set.of(v);
    add_frustum(L, v, k, depth, origin);
    L.cameras.push_back(to_camera(v, k, origin));
    L.camera_names.push_back(v.name);
  }
  for (auto& p : set.points) {
    L.pos.push_back((p.xyz - origin).cast<float>());
    L.rgb.push_back({p.rgb[0] / 255.f, p.rgb[1] / 255.f, p.rgb[2] / 255.f});
  }
  return L;
}

}  // namespace

std::vector<uint32_t> Layer::colors(const std::array<float, 3>& up) const {
  std::vector<uint32_t> out(pos.size());
  ColorBy by = color_by;
  if (by == ColorBy::rgb && rgb.empty()) by = ColorBy::height;
  if (by == ColorBy::intensity && intensity.empty()) by = ColorBy::height;
  if (by == ColorBy::normal && normals.empty()) by = ColorBy::height;
  if (by == ColorBy::normal) {
    for (size_t i = 0; i < pos.size(); ++i)
      out[i] = pack(0.5f + 0.5f * normals[i][0], 0.5f + 0.5f * normals[i][1], 0.5f + 0.5f * normals[i][2]);
  } else if (by == ColorBy::rgb) {
    for (size_t i = 0; i < pos.size(); ++i) out[i] = pack(rgb[i][0], rgb[i][1], rgb[i][2]);
  } else if (by == ColorBy::white) {
    std::fill(out.begin(), out.end(), pack(1, 1, 1));
  } else {
    std::vector<float> v(pos.size());
    for (size_t i = 0; i < pos.size(); ++i)
      v[i] =
          by == ColorBy::intensity ? intensity[i] : pos[i][0] * up[0] + pos[i][1] * up[1] + pos[i][2] * up[2];
    // 2nd..98th percentile, so a few outliers do not flatten the ramp.
    std::vector<float> s = v;
    float lo = 0, hi = 1;
    if (!s.empty()) {
      std::nth_element(s.begin(), s.begin() + s.size() / 50, s.end());
      lo = s[s.size() / 50];
      std::nth_element(s.begin(), s.begin() + (s.size() * 49) / 50, s.end());
      hi = s[(s.size() * 49) / 50];
    }
    const float inv = hi > lo ? 1.f / (hi - lo) : 0.f;
    for (size_t i = 0; i < v.size(); ++i) out[i] = ramp((v[i] - lo) * inv);
  }
  return out;
}

Layer load_layer(const std::string& path, Eigen::Vector3d& origin, bool& origin_set) {
  fs::path p(path);
  std::error_code ec;
  if (fs::is_directory(p, ec)) {
    if (fs::exists(p / "cameras.txt") || fs::exists(p / "cameras.bin"))
      return camera_layer(path, io::read_colmap(path), origin);
    if (fs::is_directory(p / "sparse")) {
      std::string m = io::colmap_model_dir(path);
      return camera_layer(m, io::read_colmap(m), origin);
    }
    if (fs::exists(p / "transforms_train.json")) {
      std::vector<std::string> splits = {(p / "transforms_train.json").string()};
      for (const char* s : {"transforms_val.json", "transforms_test.json"})
        if (fs::exists(p / s)) splits.push_back((p / s).string());
      return camera_layer(path, io::read_transforms_json(splits), origin);
    }
    fail(path, "a folder the viewer cannot open (no COLMAP model, sparse/ or transforms_train.json)");
  }
  if (!fs::is_regular_file(p, ec)) fail(path, "cannot open (no such file)");
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  if (ext == ".json") return camera_layer(path, io::read_transforms_json(path), origin);
  Layer L;
  L.name = p.filename().string();
  if (ext == ".ply" && is_splat_ply(path)) {
    L.kind = Layer::Kind::splats;
    L.model = splat::read_ply(path);
    if (L.model.size() == 0) fail(path, "no Gaussians");
    if (origin_set && origin.norm() > 0) {
      for (size_t i = 0; i < L.model.size(); ++i)
        for (int k = 0; k < 3; ++k) L.model.means[i * 3 + k] -= float(origin[k]);
    }
    return L;
  }
  if (ext == ".pxnerf") {
    L.kind = Layer::Kind::nerf;
    L.nerf = std::make_shared<const nerf::Model>(nerf::Model::load(path));
    if (origin_set && origin.norm() > 0) fail(path, "a NeRF cannot join a recentred (georeferenced) scene");
    origin_set = true;
    return L;
  }
  if (ext == ".splat") {
    L.kind = Layer::Kind::splats;
    L.model = read_splat_file(path);
    return L;
  }
  if (ext != ".ply" && ext != ".pcd" && ext != ".las" && ext != ".e57")
    fail(path, "unknown file type '" + ext +
                   "' (splat PLY or .splat, cloud PLY, PCD, LAS, E57, transforms.json, COLMAP folder)");
  io::PointCloud pc = io::read_points(path).finite();
  if (pc.empty()) fail(path, "no points");
  if (!origin_set) {
    // Georeferenced clouds (LAS/E57 at 1e5-1e7 m) lose precision in float: recentre the scene.
    auto [lo, hi] = pc.bounds();
    Eigen::Vector3d c = 0.5 * (lo + hi);
    origin = c.cwiseAbs().maxCoeff() > 1e4 ? c : Eigen::Vector3d::Zero();
    origin_set = true;
  }
  L.kind = Layer::Kind::points;
  L.pos.resize(pc.size());
  for (size_t i = 0; i < pc.size(); ++i) L.pos[i] = (pc.positions[i] - origin).cast<float>();
  L.rgb = pc.colors;
  L.intensity = pc.intensity;
  L.normals = pc.normals;
  if (L.rgb.empty()) L.color_by = ColorBy::height;
  return L;
}

Bounds scene_bounds(const std::vector<Layer>& layers) {
  std::vector<Eigen::Vector3f> pts;
  for (const auto& L : layers) {
    if (!L.visible) continue;
    // A subsample keeps this cheap for millions of points.
    if (L.kind == Layer::Kind::nerf) {
      // The corners of its grid's unit cube, in world units.
      for (int c = 0; c < 8; ++c) {
        auto w = L.nerf->world_to_grid.to_world({float(c & 1), float((c >> 1) & 1), float((c >> 2) & 1)});
        pts.push_back({w[0], w[1], w[2]});
      }
    } else if (L.kind == Layer::Kind::splats) {
      size_t step = std::max<size_t>(1, L.model.size() / 100000);
      for (size_t i = 0; i < L.model.size(); i += step)
        pts.push_back({L.model.means[i * 3], L.model.means[i * 3 + 1], L.model.means[i * 3 + 2]});
    } else {
      size_t step = std::max<size_t>(1, L.pos.size() / 100000);
      for (size_t i = 0; i < L.pos.size(); i += step) pts.push_back(L.pos[i]);
    }
  }
  Bounds b;
  if (pts.empty()) return b;
  // Median per axis, then the 90th percentile distance.
  Eigen::Vector3f c;
  for (int a = 0; a < 3; ++a) {
    std::vector<float> v(pts.size());
    for (size_t i = 0; i < pts.size(); ++i) v[i] = pts[i][a];
    std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
    c[a] = v[v.size() / 2];
  }
  std::vector<float> d(pts.size());
  for (size_t i = 0; i < pts.size(); ++i) d[i] = (pts[i] - c).norm();
  std::nth_element(d.begin(), d.begin() + (d.size() * 9) / 10, d.end());
  b.centre = {c[0], c[1], c[2]};
  b.radius = std::max(1e-3f, d[(d.size() * 9) / 10]);
  return b;
}

// ------------------------------------------------------------ FrameRenderer

FrameRenderer::FrameRenderer(gpu::Context& ctx) : ctx_(ctx) {}
FrameRenderer::~FrameRenderer() = default;

size_t FrameRenderer::splats() const { return splats_ ? splats_->size() : 0; }

void FrameRenderer::sync(std::vector<Layer>& layers, const FrameOptions& o) {
  bool splat_dirty = false, point_dirty = false, nerf_dirty = false;
  for (auto& L : layers)
    if (L.dirty)
      (L.kind == Layer::Kind::splats ? splat_dirty
       : L.kind == Layer::Kind::nerf ? nerf_dirty
                                     : point_dirty) = true;
  if (nerf_dirty) {
    field_.reset();
    for (auto& L : layers)
      if (L.kind == Layer::Kind::nerf && L.visible && !field_) {
        field_ = std::make_unique<nerf::GpuField>(ctx_, *L.nerf);
        nerf_scale_ = L.nerf->world_to_grid.s;
      }
  }
  if (splat_dirty) {
    // Visible splat layers as one model, at the highest SH degree among them.
    splat::Model m;
    m.sh_degree = 0;
    for (auto& L : layers)
      if (L.kind == Layer::Kind::splats && L.visible) m.sh_degree = std::max(m.sh_degree, L.model.sh_degree);
    for (auto& L : layers) {
      if (L.kind != Layer::Kind::splats || !L.visible) continue;
      if (L.model.sh_degree == m.sh_degree) {
        for (size_t i = 0; i < L.model.size(); ++i) m.push_from(L.model, i);
        continue;
      }
      const uint32_t K = m.coeffs(), k = L.model.coeffs();
      for (size_t i = 0; i < L.model.size(); ++i) {
        m.means.insert(m.means.end(), &L.model.means[i * 3], &L.model.means[i * 3 + 3]);
        m.scales.insert(m.scales.end(), &L.model.scales[i * 3], &L.model.scales[i * 3 + 3]);
        m.quats.insert(m.quats.end(), &L.model.quats[i * 4], &L.model.quats[i * 4 + 4]);
        m.opacities.push_back(L.model.opacities[i]);
        for (uint32_t j = 0; j < K * 3; ++j) m.sh.push_back(j < k * 3 ? L.model.sh[i * k * 3 + j] : 0.f);
      }
    }
    if (m.size() == 0) {
      splats_.reset();
    } else {
      if (!splats_) splats_ = std::make_unique<splat::Renderer>(ctx_);
      splats_->set_model(m);
    }
  }
  if (point_dirty) {
    std::vector<Eigen::Vector3f> pos;
    std::vector<uint32_t> rgba;
    ranges_.clear();
    for (auto& L : layers) {
      if (L.kind == Layer::Kind::splats || L.kind == Layer::Kind::nerf || !L.visible || L.pos.empty())
        continue;
      if (pos.size() + L.pos.size() > 0xffffffffu) fail(L.name, "more than 2^32 points in view");
      ranges_.push_back({uint32_t(pos.size()), uint32_t(L.pos.size()), std::max(1u, L.point_size)});
      pos.insert(pos.end(), L.pos.begin(), L.pos.end());
      auto c = L.colors(o.up);
      rgba.insert(rgba.end(), c.begin(), c.end());
    }
    n_points_ = pos.size();
    if (!pos.empty()) {
      if (!pos_.valid() || pos_.size() < pos.size() * 12) pos_ = gpu::Buffer(ctx_, pos.size() * 12);
      if (!rgba_.valid() || rgba_.size() < rgba.size() * 4) rgba_ = gpu::Buffer(ctx_, rgba.size() * 4);
      pos_.write(pos.data(), pos.size() * 12);
      rgba_.upload(rgba);
    }
  }
  for (auto& L : layers) L.dirty = false;
}

void FrameRenderer::render(const splat::Camera& cam, const FrameOptions& o, uint32_t out_w, uint32_t out_h) {
  if (cam.width <= 0 || cam.height <= 0 || out_w == 0 || out_h == 0 || out_w > 16384 || out_h > 16384)
    throw Error(strf("view: frame size %dx%d -> %ux%u out of range", cam.width, cam.height, out_w, out_h));
  using namespace shaderio;
  const uint32_t rw = uint32_t(cam.width), rh = uint32_t(cam.height);
  const bool have_splats = splats_ && splats_->size() > 0, have_points = n_points_ > 0 && !ranges_.empty();
  if (have_splats) {
    splat::RenderOptions ro;
    ro.background = o.background;
    ro.sh_degree = std::min(o.sh_degree, splats_->sh_degree());
    splats_->prepare(cam, ro);
  }
  const bool have_nerf = field_ && !have_splats;
  double nerf_ms = 0;
  if (have_nerf) {
    // The camera in the NeRF's grid space, OpenGL axes (c2w_gl = c2w_cv diag(1, -1, -1)).
    const auto t0 = std::chrono::steady_clock::now();
    nerf::NerfCamera nc{};
    const auto e = cam.center();
    float c2w[12];
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) c2w[r * 4 + c] = cam.R[c * 3 + r] * (c == 0 ? 1.f : -1.f);
      c2w[r * 4 + 3] = e[r];
    }
    field_->model().world_to_grid.c2w_to_grid(c2w);
    std::copy(c2w, c2w + 12, nc.c2w);
    nc.fx = cam.fx, nc.fy = cam.fy, nc.cx = cam.cx, nc.cy = cam.cy;
    nc.width = rw, nc.height = rh;
    ImageF depth;
    const ImageF rgb = field_->render(nc, o.background, &depth);
    std::vector<float> c4(size_t(rw) * rh * 4), d1(size_t(rw) * rh);
    for (size_t i = 0; i < d1.size(); ++i) {
      for (int k = 0; k < 3; ++k) c4[i * 4 + k] = rgb.data()[i * 3 + k];
      c4[i * 4 + 3] = 1;
      d1[i] = float(depth.data()[i] / nerf_scale_);
    }
    if (!nerf_color_.valid() || nerf_color_.size() < c4.size() * 4)
      nerf_color_ = gpu::Buffer(ctx_, c4.size() * 4);
    if (!nerf_depth_.valid() || nerf_depth_.size() < d1.size() * 4)
      nerf_depth_ = gpu::Buffer(ctx_, d1.size() * 4);
    nerf_color_.upload(c4);
    nerf_depth_.upload(d1);
    nerf_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }
  gpu::Stream s(ctx_);
  if (have_splats) splats_->record_forward(s);
  if (have_points) {
    s.stage("points");
    gpu::ensure_size(s, depth_, uint64_t(rw) * rh * 4);
    gpu::ensure_size(s, color_, uint64_t(rw) * rh * 4);
    s.fill(depth_, PX_VIEW_EMPTY);
    ViewPointsPush p{};
    p.depth = depth_.address();
    p.color = color_.address();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) p.r[r * 4 + c] = cam.R[r * 3 + c];
      p.r[r * 4 + 3] = cam.t[r];
    }
    p.fx = cam.fx, p.fy = cam.fy, p.cx = cam.cx, p.cy = cam.cy;
    p.width = rw, p.height = rh;
    const uint64_t pos_bytes = n_points_ * 12;
    const bool bind =
        gpu::use_bindings(ctx_, -1, std::max<uint64_t>(pos_bytes, uint64_t(rw) * rh * 4), "view points");
    const gpu::Bind b_pos = gpu::clamped_bind(ctx_, pos_, pos_bytes),
                    b_depth = gpu::clamped_bind(ctx_, depth_, uint64_t(rw) * rh * 4),
                    b_rgba = gpu::clamped_bind(ctx_, rgba_, n_points_ * 4),
                    b_color = gpu::clamped_bind(ctx_, color_, uint64_t(rw) * rh * 4);
    for (int pass = 0; pass < 2; ++pass)
      for (const Range& g : ranges_) {
        p.pos = pos_.address(uint64_t(g.first) * 12);
        p.rgba = rgba_.address(uint64_t(g.first) * 4);
        p.n = g.count, p.size = std::min(g.size, 64u), p.first = g.first;
        const gpu::Spec spec = {{PX_SPEC_VIEW_BIND, bind ? 1u : 0u}};
        if (pass == 0) s.dispatch(ctx_.kernel(kViewPointsDepth, spec), g.count, {b_pos, b_depth}, p);
        else s.dispatch(ctx_.kernel(kViewPointsColor, spec), g.count, {b_pos, b_depth, b_rgba, b_color}, p);
      }
  }
  s.stage("compose");
  gpu::ensure_size(s, out_, uint64_t(out_w) * out_h * 4);
  ViewComposePush c{};
  if (have_splats) {
    c.splat_color = splats_->out_color().address();
    c.splat_depth = splats_->out_depth().address();
  }
  if (have_nerf) c.splat_color = nerf_color_.address(), c.splat_depth = nerf_depth_.address();
  if (have_points) c.pt_depth = depth_.address(), c.pt_color = color_.address();
  c.dst = out_.address();
  for (int k = 0; k < 3; ++k) c.bg[k] = o.background[k];
  c.rw = rw, c.rh = rh, c.w = out_w, c.h = out_h, c.bgra = o.bgra ? 1u : 0u;
  c.depth_mode = o.depth ? 1u : 0u, c.near = o.depth_near, c.far = o.depth_far;
  s.dispatch(ctx_.kernel(kViewCompose), gpu::Extent{out_w, out_h}, {}, c);
  s.submit_and_wait();
  out_w_ = out_w, out_h_ = out_h;
  times_ = {};
  times_.splat_ms = times_.total_ms = nerf_ms;  // NeRF: wall time (render, download, upload)
  if (have_splats)
    for (auto& [name, ms] : splats_->prepare_timings()) times_.splat_ms += ms;
  for (auto& [name, ms] : s.timings()) {
    if (name == "points") times_.points_ms += ms;
    else if (name != "compose") times_.splat_ms += ms;
    times_.total_ms += ms;
  }
  if (have_splats)
    for (auto& [name, ms] : splats_->prepare_timings()) times_.total_ms += ms;
}

ImageU8 FrameRenderer::download_rgb(bool bgra) const {
  ImageU8 im(int(out_w_), int(out_h_), 3);
  std::vector<uint32_t> px = out_.download<uint32_t>(uint64_t(out_w_) * out_h_);
  for (size_t i = 0; i < px.size(); ++i) {
    uint8_t b0 = px[i] & 255, b1 = (px[i] >> 8) & 255, b2 = (px[i] >> 16) & 255;
    im.data()[i * 3 + 0] = bgra ? b2 : b0;
    im.data()[i * 3 + 1] = b1;
    im.data()[i * 3 + 2] = bgra ? b0 : b2;
  }
  return im;
}

}  // namespace px::view

namespace px::view {

void write_camera_json(const std::string& path, const splat::Camera& cam, const Eigen::Vector3d& origin) {
  write_camera_path(path, {cam}, origin);
}

void write_camera_path(const std::string& path, const std::vector<splat::Camera>& cams,
                       const Eigen::Vector3d& origin) {
  if (cams.empty()) fail(path, "frames: no camera to write");
  io::CameraSet set;
  std::vector<int> idx;
  for (size_t i = 0; i < cams.size(); ++i) {
    const splat::Camera& cam = cams[i];
    io::Intrinsics k;
    k.width = cam.width, k.height = cam.height;
    k.fx = cam.fx, k.fy = cam.fy, k.cx = cam.cx, k.cy = cam.cy;
    set.intrinsics.push_back(k);
    io::CameraView v;
    v.name = cams.size() == 1 ? "view" : strf("view_%03zu", i);
    v.intrinsics = int(i);
    Eigen::Matrix3d R;
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) R(r, c) = cam.R[r * 3 + c];
    const auto e = cam.center();
    v.c2w.block<3, 3>(0, 0) = R.transpose();
    v.c2w.block<3, 1>(0, 3) = Eigen::Vector3d(e[0], e[1], e[2]) + origin;
    set.views.push_back(v);
    idx.push_back(int(i));
  }
  io::write_transforms_json(path, set, idx);
}

splat::Camera read_camera_json(const std::string& path, const Eigen::Vector3d& origin, int width,
                               int height) {
  auto views = splat::load_cameras(path, width, height);
  if (views.empty()) fail(path, "frames: no camera");
  splat::Camera c = views[0].cam;
  // p_world = p_scene + origin: t' = t + R origin.
  for (int r = 0; r < 3; ++r)
    c.t[r] += float(c.R[r * 3] * origin[0] + c.R[r * 3 + 1] * origin[1] + c.R[r * 3 + 2] * origin[2]);
  return c;
}

splat::Camera scaled(const splat::Camera& cam, int w, int h) {
  splat::Camera c = cam;
  const float sx = float(w) / cam.width, sy = float(h) / cam.height;
  c.fx *= sx, c.cx *= sx, c.fy *= sy, c.cy *= sy;
  c.width = w, c.height = h;
  return c;
}

}  // namespace px::view
