#include "run_files.h"

#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"

namespace px::cli {
namespace fs = std::filesystem;

std::string BackgroundArg::chosen() const {
  if (white && bg == "black") fail("--white-bg", "contradicts --bg black");
  return white ? "white" : bg;
}

void add_background_option(CLI::App& cmd, BackgroundArg& b, const std::string& default_text) {
  cmd.add_option("--bg", b.bg,
                 "Background RGBA is composited over: black or white (default: " + default_text + ")")
      ->check(CLI::IsMember({"black", "white"}));
  cmd.add_flag("--white-bg", b.white, "Same as --bg white");
}

void add_video_option(CLI::App& cmd, VideoArg& v) {
  cmd.add_option("--video", v.path, "Also write the frames, in order, as an MP4 (H.264) file");
  cmd.add_option("--fps", v.fps, "Frames per second of --video (default 30)")->check(CLI::Range(1, 240));
}

std::array<float, 3> background_rgb(const std::string& name) {
  return name == "white" ? std::array<float, 3>{1, 1, 1} : std::array<float, 3>{0, 0, 0};
}

std::string recorded_background(const fs::path& model) {
  const fs::path c = model.parent_path() / "config.json";
  if (!fs::exists(c)) return "";
  try {
    const auto j = nlohmann::json::parse(read_text(c));
    if (!j.contains("white_bg")) return "";
    return j.at("white_bg").get<bool>() ? "white" : "black";
  } catch (const std::exception& e) {
    fail(c.string(), std::string("white_bg: not readable (") + e.what() + ")");
  }
}

void write_json(const fs::path& p, const nlohmann::json& j) {
  write_atomic(p, [&](const fs::path& tmp) {
    std::ofstream f(tmp);
    f << j.dump(2) << "\n";
    if (!f) fail(tmp.string(), "write failed");
  });
}

nlohmann::json earlier_evaluations(const fs::path& checkpoint, const std::string& key, uint64_t upto) {
  nlohmann::json kept = nlohmann::json::array();
  const fs::path m = checkpoint.parent_path() / "metrics.json";
  if (checkpoint.empty() || !fs::exists(m)) return kept;
  try {
    const auto j = nlohmann::json::parse(read_text(m));
    for (const auto& e : j.value("evaluations", nlohmann::json::array()))
      if (e.value(key, uint64_t(0)) <= upto) kept.push_back(e);
  } catch (const std::exception& e) {
    log::warn("%s: evaluations: not readable (%s); the resumed run's metrics.json starts without them",
              m.string().c_str(), e.what());
  }
  return kept;
}

}  // namespace px::cli
