#include "points_bench.h"

#include <Eigen/Geometry>

#include <cstdio>
#include <fstream>
#include <thread>

#include "core/error.h"
#include "core/log.h"
#include "core/timer.h"
#include "io/points_io.h"
#include "points/features.h"
#include "points/filters.h"
#include "points/normals.h"
#include "points/registration.h"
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
  P.block<3, 3>(0, 0) = Eigen::AngleAxisd(60.0 * M_PI / 180.0, Eigen::Vector3d(0.3, 0.2, 1.0).normalized()).toRotationMatrix();
  P.block<3, 1>(0, 3) = Eigen::Vector3d(4.0, -3.0, 2.5).normalized() * 5.8;
  return P;
}

json reg_json(double ms, const points::RegistrationResult& r, const Eigen::Matrix4d& T, const Eigen::Matrix4d& gt) {
  auto [rot, tr] = points::pose_error(T, gt);
  return {{"ms", ms}, {"rot_deg", rot}, {"trans_m", tr}, {"fitness", r.fitness}, {"inlier_rmse", r.inlier_rmse}, {"iterations", r.iterations}};
}

json open3d(const std::string& dir, int reps) {
  std::string cmd = std::string("/usr/bin/python3 ") + PX_BENCH_DIR + "/points_open3d.py '" + dir + "' " + std::to_string(reps) + " 2>/dev/null";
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
    ours["voxel_gpu"] = {{"ms", best_ms(4 * reps, [&] { n = points::voxel_downsample_gpu(ctx, src, 0.25).size(); })}, {"points", 0}};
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
  std::string s = strf("%-9s %10s %10s %8s   %-22s %-22s\n", "step", "ours ms", "open3d ms", "speedup", "ours err (deg, cm)", "open3d err (deg, cm)");
  for (const char* k : {"voxel", "voxel_gpu", "normals", "icp", "p2plane", "gicp", "ndt", "fpfh", "ransac"}) {
    if (!r["steps"].contains(k)) continue;
    const json& st = r["steps"][k];
    auto err = [](const json& v) {
      return v.contains("rot_deg") ? strf("%.3f, %.1f", v["rot_deg"].get<double>(), 100 * v["trans_m"].get<double>()) : std::string("-");
    };
    bool peer = st.contains("open3d");
    s += strf("%-9s %10.2f %10s %8s   %-22s %-22s\n", k, st["ours"]["ms"].get<double>(),
              peer ? strf("%.2f", st["open3d"]["ms"].get<double>()).c_str() : "-",
              peer ? strf("%.2fx", st["speedup"].get<double>()).c_str() : "-", err(st["ours"]).c_str(),
              peer ? err(st["open3d"]).c_str() : "-");
  }
  return s;
}

}  // namespace px::bench
