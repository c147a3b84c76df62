// The output layout of the Inria 3DGS code, so SIBR's viewer and Inria's
// scripts (render.py, metrics.py) open a Parallax run.
#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "splat/trainer.h"

namespace px::splat {
namespace fs = std::filesystem;

namespace {
// Python's repr of a str, as argparse.Namespace prints it in cfg_args.
std::string py_str(const std::string& s) {
  std::string o = "'";
  for (char c : s) {
    if (c == '\\' || c == '\'') o += '\\';
    o += c;
  }
  return o + "'";
}
}  // namespace

void write_inria_layout(const std::string& dir, const Model& m, const Dataset& d, const InriaRun& run) {
  const fs::path out(dir);
  const fs::path ply =
      out / "point_cloud" / ("iteration_" + std::to_string(run.iteration)) / "point_cloud.ply";
  fs::create_directories(ply.parent_path());
  // A hard link to the run's point_cloud.ply when there is one (no second copy on disk).
  std::error_code ec;
  fs::remove(ply, ec);
  if (!fs::exists(out / "point_cloud.ply") || (fs::create_hard_link(out / "point_cloud.ply", ply, ec), ec))
    write_ply(ply.string(), m);
  // cameras.json: camera_to_JSON of utils/camera_utils.py, test views then train views as the
  // reference lists them: position the centre, rotation camera-to-world (OpenCV axes), row-major.
  nlohmann::json cams = nlohmann::json::array();
  for (const auto* split : {&d.test, &d.train})
    for (const View& v : *split) {
      const Camera& c = v.cam;
      nlohmann::json rot = nlohmann::json::array();
      for (int r = 0; r < 3; ++r) rot.push_back({c.R[0 * 3 + r], c.R[1 * 3 + r], c.R[2 * 3 + r]});
      const auto p = c.center();
      cams.push_back({{"id", cams.size()},
                      {"img_name", fs::path(v.name).stem().string()},
                      {"width", c.width},
                      {"height", c.height},
                      {"position", {p[0], p[1], p[2]}},
                      {"rotation", rot},
                      {"fy", c.fy},
                      {"fx", c.fx}});
    }
  write_atomic(out / "cameras.json", [&](const fs::path& tmp) {
    std::ofstream f(tmp);
    f << cams.dump() << "\n";
    close_checked(f, (out / "cameras.json").string());
  });
  // cfg_args: str(argparse.Namespace) of the reference's ModelParams, which SIBR parses for
  // source_path (the images) and white_background.
  const std::string cfg =
      "Namespace(data_device='cuda', eval=" + std::string(d.test.empty() ? "False" : "True") +
      ", images='images', model_path=" + py_str(fs::absolute(out).string()) +
      ", resolution=-1, sh_degree=" + std::to_string(m.sh_degree) +
      ", source_path=" + py_str(fs::absolute(run.source).string()) +
      ", white_background=" + (run.white_background ? "True" : "False") + ")";
  write_atomic(out / "cfg_args", [&](const fs::path& tmp) {
    std::ofstream f(tmp);
    f << cfg;
    close_checked(f, (out / "cfg_args").string());
  });
}

}  // namespace px::splat
