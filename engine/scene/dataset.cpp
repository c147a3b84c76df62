#include "scene/dataset.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "core/timer.h"
#include "io/image_io.h"
#include "scene/distortion.h"
#include "scene/renderer.h"

namespace fs = std::filesystem;

namespace px::scene {

void DatasetOptions::check() const {
  check_option(views >= 0 && views <= 100000, "--views", "must be 0..100000");
  check_option(width >= 0 && width <= 8192 && height >= 0 && height <= 8192, "--width/--height",
               "must be 1..8192");
  check_option((width == 0) == (height == 0), "--width/--height", "give both or neither");
  check_option(split[0] >= 0 && split[1] >= 0 && split[2] >= 0 && split[0] + split[1] + split[2] == 100,
               "--split", "three non-negative percentages summing to 100, e.g. 80/10/10");
  check_option(split[0] > 0, "--split", "the train split must not be empty");
  check_option(points >= 0 && points <= 10000000, "--points", "must be 0..10000000");
  check_option(supersample == 0 || supersample == 1 || supersample == 3 || supersample == 5, "--supersample",
               "must be 1, 3 or 5");
}

std::vector<int> assign_splits(int n, const int p[3]) {
  std::vector<int> out(static_cast<size_t>(n));
  int count[3] = {0, 0, 0};
  for (int i = 0; i < n; ++i) {
    int best = 0;
    double lag = -1e30;
    for (int s = 0; s < 3; ++s) {
      if (p[s] == 0) continue;
      double l = (i + 1) * p[s] / 100.0 - count[s];
      if (l > lag + 1e-9) lag = l, best = s;
    }
    out[size_t(i)] = best;
    ++count[best];
  }
  return out;
}

namespace {

void write_mask(const std::string& path, const ImageU16& m, size_t objects) {
  if (objects > 255) return io::write_png16(path, m);
  ImageU8 o(m.width(), m.height(), 1);
  for (size_t i = 0; i < m.pixels(); ++i) o.data()[i] = uint8_t(m.data()[i]);
  io::write_png(path, o);
}

void apply(Scene& sc, const DatasetOptions& o) {
  o.check();
  if (o.width) set_resolution(sc, o.width, o.height);
  if (o.views) sc.views.views = o.views;
  if (o.supersample) sc.supersample = o.supersample;
}

Eigen::Vector3d unproject(const io::Intrinsics& k, const Eigen::Matrix4d& c2w, double u, double v, double z) {
  Eigen::Vector2d x((u - k.cx) / k.fx, (v - k.cy) / k.fy);
  if (k.dist.any()) x = undistort(x, k.dist);
  Eigen::Vector4d p = c2w * Eigen::Vector4d(x.x() * z, x.y() * z, z, 1);
  return p.head<3>();
}

}  // namespace

DatasetStats write_multiview(gpu::Context& ctx, Scene sc, const std::string& dir, const DatasetOptions& o) {
  apply(sc, o);
  Timer t;
  const io::Intrinsics& k = sc.intrinsics;
  std::vector<Eigen::Matrix4d> poses = rig_poses(sc.views);
  Renderer r(ctx, sc);
  std::vector<int> split = assign_splits(int(poses.size()), o.split);
  static const char* names[3] = {"train", "val", "test"};
  bool alpha = sc.background.type == BackgroundType::transparent;
  io::CameraSet set;
  set.intrinsics.push_back(k);
  set.root = dir;
  DatasetStats st;
  std::vector<int> idx[3];
  int counter[3] = {0, 0, 0};
  for (int s = 0; s < 3; ++s)
    if (o.split[s] > 0) fs::create_directories(fs::path(dir) / names[s]);
  std::vector<std::string> colmap_names;
  // Render and write in batches; only depth and 8-bit colour stay in memory
  // (for the COLMAP points), so long, large renders fit.
  std::vector<ImageF> depth(poses.size());
  std::vector<ImageU8> color(poses.size());
  double gpu_ms = 0;
  const size_t batch = 16;
  std::vector<ViewImages> im;
  for (size_t i = 0; i < poses.size(); ++i) {
    if (i % batch == 0) {
      std::vector<Eigen::Matrix4d> chunk(poses.begin() + long(i),
                                         poses.begin() + long(std::min(poses.size(), i + batch)));
      im = r.render(k, chunk, sc.supersample | 1);
      gpu_ms += r.gpu_ms();
    }
    ViewImages& vi = im[i % batch];
    int s = split[i];
    std::string stem = strf("%s/r_%03d", names[s], counter[s]++);
    std::string base = (fs::path(dir) / stem).string();
    color[i] = to_u8(vi.color, alpha ? 4 : 3);
    io::write_png(base + ".png", color[i]);
    io::write_exr(base + "_depth.exr", vi.depth);
    io::write_exr(base + "_normal.exr", vi.normal);
    write_mask(base + "_mask.png", vi.instance, sc.objects.size());
    depth[i] = std::move(vi.depth);
    io::CameraView v;
    v.name = "./" + stem + ".png";  // with its extension: nerfstudio's parser takes file_path as the file
    v.c2w = poses[i];
    v.id = int(i);
    idx[s].push_back(int(set.views.size()));
    set.views.push_back(v);
    colmap_names.push_back(stem + ".png");
  }
  for (int s = 0; s < 3; ++s) {
    io::write_transforms_json((fs::path(dir) / strf("transforms_%s.json", names[s])).string(), set, idx[s]);
    st.counts[s] = int(idx[s].size());
  }
  log::debug("scene %s: images written at %.2f s", sc.name.c_str(), t.seconds());
  // COLMAP: points sampled on visible surfaces (random pixels of random
  // views), each with its track over every view that sees it.
  io::CameraSet cm = set;
  for (size_t i = 0; i < cm.views.size(); ++i) cm.views[i].name = colmap_names[i];
  std::vector<std::vector<io::Observation>> tracks;
  std::mt19937 rng(1234);
  std::uniform_int_distribution<int> pv(0, int(poses.size()) - 1), px(0, k.width - 1), py(0, k.height - 1);
  std::vector<Eigen::Matrix4d> w2c;
  for (auto& p : poses) w2c.push_back(p.inverse());
  for (int n = 0, tries = 0; n < o.points && tries < o.points * 20; ++tries) {
    int v = pv(rng), x = px(rng), y = py(rng);
    float z = depth[size_t(v)].at(x, y);
    if (z <= 0) continue;
    io::Point3 pt;
    pt.xyz = unproject(k, poses[size_t(v)], x + 0.5, y + 0.5, z);
    for (int c = 0; c < 3; ++c) pt.rgb[c] = color[size_t(v)].at(x, y, c);
    std::vector<io::Observation> tr;
    for (size_t j = 0; j < poses.size(); ++j) {
      Eigen::Vector3d pc = (w2c[j] * pt.xyz.homogeneous()).head<3>();
      if (pc.z() <= 0.01) continue;
      Eigen::Vector2d q = project(k, pc);
      int qx = int(std::floor(q.x())), qy = int(std::floor(q.y()));
      if (qx < 0 || qy < 0 || qx >= k.width || qy >= k.height) continue;
      float zj = depth[j].at(qx, qy);
      if (zj <= 0 || std::abs(zj - pc.z()) > 0.01 * pc.z()) continue;
      tr.push_back({int(j), q.x(), q.y()});
    }
    cm.points.push_back(pt);
    tracks.push_back(std::move(tr));
    ++n;
  }
  io::write_colmap_text((fs::path(dir) / "sparse" / "0").string(), cm, tracks);
  log::debug("scene %s: COLMAP model written at %.2f s", sc.name.c_str(), t.seconds());
  st.views = int(poses.size());
  st.width = k.width, st.height = k.height;
  st.points = cm.points.size();
  st.gpu_ms = gpu_ms;
  st.seconds = t.seconds();
  return st;
}

void stereo_ground_truth(const ImageF& dl, const ImageF& dr, double fx, double baseline, ImageF& disp,
                         ImageU8& mask) {
  int w = dl.width(), h = dl.height();
  disp = ImageF(w, h, 1, std::numeric_limits<float>::infinity());
  mask = ImageU8(w, h, 1, 0);
  auto d_of = [&](float z) { return float(fx * baseline / z); };
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      float z = dl.at(x, y);
      if (z <= 0) continue;
      float d = d_of(z);
      disp.at(x, y) = d;
      // Where the surface lands in the right image: centre x + 0.5 - d.
      double xr = x + 0.5 - d;
      int j0 = int(std::floor(xr - 0.5));
      bool vis = false;
      for (int j = j0; j <= j0 + 1; ++j) {
        if (j < 0 || j >= w) continue;
        float zr = dr.at(j, y);
        if (zr <= 0) continue;
        if (std::abs(d_of(zr) - d) < 1.0f + 0.02f * d) vis = true;
      }
      mask.at(x, y) = vis ? 255 : 128;
    }
}

DatasetStats write_stereo(gpu::Context& ctx, Scene sc, const std::string& dir, const DatasetOptions& o) {
  apply(sc, o);
  if (!sc.stereo) fail(sc.source, "stereo: missing (the scene has no stereo rig)");
  Timer t;
  io::Intrinsics k = sc.intrinsics;
  if (k.dist.any()) {
    log::warn("%s: stereo pairs are rendered rectified; camera.distortion is ignored", sc.source.c_str());
    k.dist = {};
  }
  std::vector<Eigen::Matrix4d> poses = rig_poses(*sc.stereo);
  Renderer r(ctx, sc);
  std::vector<ViewImages> im = r.render(k, poses, sc.supersample | 1);
  fs::create_directories(dir);
  fs::path d(dir);
  bool alpha = sc.background.type == BackgroundType::transparent;
  io::write_png((d / "left.png").string(), to_u8(im[0].color, alpha ? 4 : 3));
  io::write_png((d / "right.png").string(), to_u8(im[1].color, alpha ? 4 : 3));
  io::write_exr((d / "depth_left.exr").string(), im[0].depth);
  io::write_exr((d / "depth_right.exr").string(), im[1].depth);
  io::write_exr((d / "normal_left.exr").string(), im[0].normal);
  write_mask((d / "mask_left.png").string(), im[0].instance, sc.objects.size());
  ImageF disp;
  ImageU8 mask;
  double B = sc.stereo->baseline;
  stereo_ground_truth(im[0].depth, im[1].depth, k.fx, B, disp, mask);
  io::write_pfm((d / "disp_left.pfm").string(), disp);
  io::write_png((d / "mask_occ.png").string(), mask);
  float dmax = 0;
  for (size_t i = 0; i < disp.pixels(); ++i)
    if (std::isfinite(disp.data()[i])) dmax = std::max(dmax, disp.data()[i]);
  int ndisp = std::max(16, int(std::ceil((dmax + 1) / 16.0)) * 16);
  // calib.txt is Middlebury's (OpenCV's) convention, pixel centres at integers: cx - 0.5 (docs/formats.md).
  const double cx = k.cx - 0.5, cy = k.cy - 0.5;
  std::string calib = strf(
      "cam0=[%.10g 0 %.10g; 0 %.10g %.10g; 0 0 1]\ncam1=[%.10g 0 %.10g; 0 %.10g %.10g; 0 0 1]\n"
      "doffs=0\nbaseline=%.10g\nwidth=%d\nheight=%d\nndisp=%d\nvmin=0\nvmax=%d\n",
      k.fx, cx, k.fy, cy, k.fx, cx, k.fy, cy, B * 1000.0, k.width, k.height, ndisp, int(std::ceil(dmax)));
  write_atomic(d / "calib.txt", [&](const fs::path& tmp) {
    std::ofstream f(tmp);
    f << calib;
    close_checked(f, (d / "calib.txt").string());
  });
  io::CameraSet set;
  set.intrinsics.push_back(k);
  for (int i = 0; i < 2; ++i) {
    io::CameraView v;
    v.name = i == 0 ? "./left.png" : "./right.png";
    v.c2w = poses[size_t(i)];
    v.id = i;
    set.views.push_back(v);
  }
  io::write_transforms_json((d / "transforms.json").string(), set, {0, 1});
  DatasetStats st;
  st.views = 2;
  st.width = k.width, st.height = k.height;
  st.gpu_ms = r.gpu_ms();
  st.seconds = t.seconds();
  st.max_disparity = dmax;
  return st;
}

}  // namespace px::scene
