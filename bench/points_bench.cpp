#include "points_bench.h"

#include <Eigen/Geometry>

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <optional>
#include <thread>

#include "core/error.h"
#include "core/log.h"
#include "core/timer.h"
#include "io/points_io.h"
#include "points/features.h"
#include "points/filters.h"
#include "points/normals.h"
#include "points/registration.h"
#include "points/tsdf_gpu.h"
#include "points/voxel_gpu.h"

namespace px::bench {
namespace {

using nlohmann::json;

template <class F>
double best_ms(int reps, F&& f) {
  double best = 1e30;
  for (int i = 0; i < reps; ++i) {
    Timer t;
    f();
    best = std::min(best, t.ms());
  }
  return best;
}

// The perturbation of bench/points_open3d.py: 60 deg about (0.3, 0.2, 1), 5.8 m.
Eigen::Matrix4d perturbation() {
  Eigen::Matrix4d P = Eigen::Matrix4d::Identity();
  P.block<3, 3>(0, 0) =
      Eigen::AngleAxisd(60.0 * M_PI / 180.0, Eigen::Vector3d(0.3, 0.2, 1.0).normalized()).toRotationMatrix();
  P.block<3, 1>(0, 3) = Eigen::Vector3d(4.0, -3.0, 2.5).normalized() * 5.8;
  return P;
}

json reg_json(double ms, const points::RegistrationResult& r, const Eigen::Matrix4d& T,
              const Eigen::Matrix4d& gt) {
  auto [rot, tr] = points::pose_error(T, gt);
  return {{"ms", ms},
          {"rot_deg", rot},
          {"trans_m", tr},
          {"fitness", r.fitness},
          {"inlier_rmse", r.inlier_rmse},
          {"iterations", r.iterations}};
}

// Runs a peer script; its stdout is one JSON object (null when it fails).
json run_json(const std::string& cmd) {
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return nullptr;
  std::string out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  int rc = pclose(p);
  if (rc != 0 || out.empty()) return nullptr;
  try {
    return json::parse(out);
  } catch (...) {
    return nullptr;
  }
}

json open3d(const std::string& dir, int reps) {
  return run_json(std::string("/usr/bin/python3 ") + PX_BENCH_DIR + "/points_open3d.py '" + dir + "' " +
                  std::to_string(reps) + " 2>/dev/null");
}

// TSDF scene: a room corner (floor, two walls) with a sphere and a box,
// rendered analytically as 640x480 z-depth + colour from 10 poses on an arc.
struct TsdfFrame {
  ImageF depth, color;
  Eigen::Matrix4d T;
};
constexpr int kTsdfW = 640, kTsdfH = 480;
const points::Intrinsics kTsdfK{525, 525, 319.5, 239.5};

std::vector<TsdfFrame> tsdf_scene() {
  const Eigen::Vector3d sc(1.5, 1.5, 0.5), look(1.4, 1.4, 0.5);
  const double sr = 0.5;
  std::vector<TsdfFrame> out;
  for (int i = 0; i < 10; ++i) {
    double a = M_PI / 4 + (i - 4.5) * 0.08;
    Eigen::Vector3d eye = look + Eigen::Vector3d(2.6 * std::cos(a), 2.6 * std::sin(a), 1.0 + 0.05 * i);
    Eigen::Vector3d z = (look - eye).normalized(), x = z.cross(Eigen::Vector3d::UnitZ()).normalized(),
                    y = z.cross(x);
    TsdfFrame f{ImageF(kTsdfW, kTsdfH, 1), ImageF(kTsdfW, kTsdfH, 3), Eigen::Matrix4d::Identity()};
    f.T.block<3, 1>(0, 0) = x, f.T.block<3, 1>(0, 1) = y, f.T.block<3, 1>(0, 2) = z,
                       f.T.block<3, 1>(0, 3) = eye;
    for (int v = 0; v < kTsdfH; ++v)
      for (int u = 0; u < kTsdfW; ++u) {
        Eigen::Vector3d ray =
            x * ((u - kTsdfK.cx) / kTsdfK.fx) + y * ((v - kTsdfK.cy) / kTsdfK.fy) + z;  // unit camera z
        double best = 1e30;
        Eigen::Vector3f col(0, 0, 0);
        auto hit = [&](double t, Eigen::Vector3f c) {
          if (t > 0 && t < best) best = t, col = c;
        };
        // Planes z = 0, x = 0, y = 0 (the room corner), bounded to 4 m.
        for (int k = 0; k < 3; ++k) {
          if (std::abs(ray[k]) < 1e-12) continue;
          double t = -eye[k] / ray[k];
          Eigen::Vector3d p = eye + t * ray;
          if (p.maxCoeff() <= 4 && p.minCoeff() >= -1e-9)
            hit(t, Eigen::Vector3f(0.3f + 0.2f * float(k), 0.5f, float(int(std::floor(4 * p.sum())) & 1)));
        }
        Eigen::Vector3d oc = eye - sc;
        double b = ray.dot(oc), aa = ray.squaredNorm(), disc = b * b - aa * (oc.squaredNorm() - sr * sr);
        if (disc > 0) hit((-b - std::sqrt(disc)) / aa, Eigen::Vector3f(0.9f, 0.2f, 0.1f));
        // Box [0.3, 0.9] x [1.9, 2.5] x [0, 0.7] (slab test).
        Eigen::Vector3d lo(0.3, 1.9, 0), hi(0.9, 2.5, 0.7);
        double t0 = 0, t1 = 1e30;
        for (int k = 0; k < 3; ++k) {
          double ta = (lo[k] - eye[k]) / ray[k], tb = (hi[k] - eye[k]) / ray[k];
          t0 = std::max(t0, std::min(ta, tb)), t1 = std::min(t1, std::max(ta, tb));
        }
        if (t0 < t1) hit(t0, Eigen::Vector3f(0.1f, 0.3f, 0.8f));
        f.depth.at(u, v) = best < 1e29 ? float(best) : 0.f;
        for (int c = 0; c < 3; ++c) f.color.at(u, v, c) = col[c];
      }
    out.push_back(std::move(f));
  }
  return out;
}

// Open3D's ScalableTSDFVolume on the same frames, written as raw float32
// files for bench/tsdf_open3d.py.
json open3d_tsdf(const std::vector<TsdfFrame>& frames, const points::TsdfOptions& o, int reps) {
  std::string dir =
      (std::filesystem::temp_directory_path() / strf("px-tsdf-bench-%d", int(getpid()))).string();
  std::filesystem::create_directories(dir);
  json meta = {{"width", kTsdfW},          {"height", kTsdfH},       {"fx", kTsdfK.fx},  {"fy", kTsdfK.fy},
               {"cx", kTsdfK.cx},          {"cy", kTsdfK.cy},        {"voxel", o.voxel}, {"trunc", o.trunc},
               {"max_depth", o.max_depth}, {"frames", json::array()}};
  for (size_t i = 0; i < frames.size(); ++i) {
    std::ofstream(dir + strf("/depth_%zu.f32", i), std::ios::binary)
        .write(reinterpret_cast<const char*>(frames[i].depth.data()), 4ll * kTsdfW * kTsdfH);
    std::ofstream(dir + strf("/color_%zu.f32", i), std::ios::binary)
        .write(reinterpret_cast<const char*>(frames[i].color.data()), 12ll * kTsdfW * kTsdfH);
    json T = json::array();
    for (int r = 0; r < 4; ++r)
      T.push_back({frames[i].T(r, 0), frames[i].T(r, 1), frames[i].T(r, 2), frames[i].T(r, 3)});
    meta["frames"].push_back(T);
  }
  std::ofstream(dir + "/meta.json") << meta.dump();
  std::string cmd = std::string("/usr/bin/python3 ") + PX_BENCH_DIR + "/tsdf_open3d.py '" + dir + "' " +
                    std::to_string(reps) + " 2>/dev/null";
  json r = run_json(cmd);
  std::filesystem::remove_all(dir);
  return r;
}

// TSDF steps: integration of all frames (CPU threads, GPU) and extraction.
void tsdf_bench(json& ours, json& peer, int reps, bool with_peers) {
  auto frames = tsdf_scene();
  points::TsdfOptions o;
  o.voxel = 0.01, o.trunc = 0.04, o.max_depth = 4.0;
  auto fuse_cpu = [&] {
    points::TsdfVolume v(o);
    for (auto& f : frames) v.integrate(f.depth, &f.color, kTsdfK, f.T);
    return v;
  };
  std::optional<points::TsdfVolume> vol;
  ours["tsdf"] = {{"ms", best_ms(reps, [&] { vol.emplace(fuse_cpu()); })}, {"frames", frames.size()}};
  ours["tsdf"]["blocks"] = vol->block_count();
  io::PointCloud mesh;
  ours["tsdf_mesh"] = {{"ms", best_ms(reps, [&] { mesh = vol->extract_mesh(); })},
                       {"triangles", mesh.triangles.size()}};
  try {
    auto& ctx = gpu::default_context();
    auto fuse_gpu = [&] {
      auto v = std::make_unique<points::TsdfVolumeGpu>(ctx, o);
      for (auto& f : frames) v->integrate(f.depth, &f.color, kTsdfK, f.T);
      return v;
    };
    fuse_gpu();  // builds the pipelines
    std::unique_ptr<points::TsdfVolumeGpu> g;
    ours["tsdf_gpu"] = {{"ms", best_ms(reps, [&] { g = fuse_gpu(); })},
                        {"blocks", g->block_count()},
                        {"device", ctx.features().name}};
    io::PointCloud gm;
    ours["tsdf_gpu_mesh"] = {{"ms", best_ms(reps, [&] { gm = g->extract_mesh(); })},
                             {"triangles", gm.triangles.size()}};
  } catch (const std::exception& e) {
    log::warn("bench points: GPU TSDF skipped: %s", e.what());
  }
  if (!with_peers) return;
  json p = open3d_tsdf(frames, o, reps);
  if (!p.is_object()) return;
  if (!peer.is_object()) peer = json::object();
  for (auto& [k, v] : p.items()) peer[k] = v;
}

}  // namespace

json run_points_bench(const std::string& dir, int reps, bool with_peers) {
  io::PointCloud src = io::read_points(dir + "/source.ply"), tgt = io::read_points(dir + "/target.ply");
  Eigen::Matrix4d gt = points::read_matrix4(dir + "/T_target_source.txt");
  json ours;
  io::PointCloud s, t;
  ours["voxel"] = {{"ms", best_ms(4 * reps, [&] { s = points::voxel_downsample(src, 0.25); })}};
  ours["voxel"]["points"] = s.size();
  t = points::voxel_downsample(tgt, 0.25);
  // The same downsample on the default Vulkan device (lavapipe in CI);
  // the first call builds pipelines and is not timed.
  try {
    auto& ctx = gpu::default_context();
    points::voxel_downsample_gpu(ctx, src, 0.25);
    size_t n = 0;
    ours["voxel_gpu"] = {
        {"ms", best_ms(4 * reps, [&] { n = points::voxel_downsample_gpu(ctx, src, 0.25).size(); })},
        {"points", 0}};
    ours["voxel_gpu"]["points"] = n;
    ours["voxel_gpu"]["device"] = ctx.features().name;
  } catch (const std::exception& e) {
    log::warn("bench points: GPU voxel step skipped: %s", e.what());
  }
  auto hyb = points::Neighbourhood::Hybrid(1.0, 20);
  ours["normals"] = {{"ms", best_ms(4 * reps, [&] { points::estimate_normals(s, hyb); })}};
  points::estimate_normals(t, hyb);
  points::IcpOptions o;
  o.max_dist = 1.0;
  Eigen::Matrix4d I = Eigen::Matrix4d::Identity();
  points::RegistrationResult r;
  double ms = best_ms(reps, [&] { r = points::icp_point_to_point(s, t, I, o); });
  ours["icp"] = reg_json(ms, r, r.T, gt);
  ms = best_ms(reps, [&] { r = points::icp_point_to_plane(s, t, I, o); });
  ours["p2plane"] = reg_json(ms, r, r.T, gt);
  ms = best_ms(reps, [&] { r = points::gicp(s, t, I, o); });
  ours["gicp"] = reg_json(ms, r, r.T, gt);
  points::NdtOptions no;
  ms = best_ms(reps, [&] { r = points::ndt(s, t, I, no); });
  ours["ndt"] = reg_json(ms, r, r.T, gt);
  std::vector<points::Fpfh> fs, ft;
  auto fnb = points::Neighbourhood::Hybrid(1.25, 100);
  ours["fpfh"] = {{"ms", best_ms(reps, [&] { fs = points::compute_fpfh(s, fnb); })}};
  ft = points::compute_fpfh(t, fnb);
  Eigen::Matrix4d P = perturbation();
  io::PointCloud sp = s;
  for (auto& p : sp.positions) p = P.block<3, 3>(0, 0) * p + P.block<3, 1>(0, 3);
  points::RansacOptions ro;
  ms = best_ms(std::max(1, reps / 2), [&] { r = points::ransac_registration(sp, t, fs, ft, ro); });
  ours["ransac"] = reg_json(ms, r, Eigen::Matrix4d(r.T * P), gt);

  json peer = with_peers ? open3d(dir, reps) : json(nullptr);
  tsdf_bench(ours, peer, reps, with_peers);
  json steps;
  for (auto& [k, v] : ours.items()) {
    steps[k]["ours"] = v;
    if (peer.is_object() && peer.contains(k)) {
      steps[k]["open3d"] = peer[k];
      steps[k]["speedup"] = peer[k]["ms"].get<double>() / std::max(1e-6, v["ms"].get<double>());
    }
  }
  return {{"machine", strf("%u hardware threads", std::thread::hardware_concurrency())},
          {"reps", reps},
          {"open3d", peer.is_object()},
          {"steps", steps}};
}

std::string format_points_bench(const json& r) {
  std::string s = strf("%-13s %10s %10s %8s   %-22s %-22s\n", "step", "ours ms", "open3d ms", "speedup",
                       "ours err (deg, cm)", "open3d err (deg, cm)");
  for (const char* k : {"voxel", "voxel_gpu", "normals", "icp", "p2plane", "gicp", "ndt", "fpfh", "ransac",
                        "tsdf", "tsdf_gpu", "tsdf_mesh", "tsdf_gpu_mesh"}) {
    if (!r["steps"].contains(k)) continue;
    const json& st = r["steps"][k];
    auto err = [](const json& v) {
      return v.contains("rot_deg")
                 ? strf("%.3f, %.1f", v["rot_deg"].get<double>(), 100 * v["trans_m"].get<double>())
                 : std::string("-");
    };
    bool peer = st.contains("open3d");
    s += strf("%-13s %10.2f %10s %8s   %-22s %-22s\n", k, st["ours"]["ms"].get<double>(),
              peer ? strf("%.2f", st["open3d"]["ms"].get<double>()).c_str() : "-",
              peer ? strf("%.2fx", st["speedup"].get<double>()).c_str() : "-", err(st["ours"]).c_str(),
              peer ? err(st["open3d"]).c_str() : "-");
  }
  return s;
}

}  // namespace px::bench
