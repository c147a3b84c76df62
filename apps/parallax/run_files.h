#pragma once
// Files a training command writes into its --out folder (nerf and splat).
#include <CLI/CLI.hpp>
#include <array>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

namespace px::cli {

// Writes JSON atomically (a cut-short run never leaves half a file).
void write_json(const std::filesystem::path& p, const nlohmann::json& j);

// The `evaluations` of the run a checkpoint came from (metrics.json beside
// it) up to and including step `upto`, so that a resumed run's metrics.json
// keeps the scores before the resume. `key` names the step field. Missing
// or unreadable: none (a warning for the latter).
nlohmann::json earlier_evaluations(const std::filesystem::path& checkpoint, const std::string& key,
                                   uint64_t upto);

// The background RGBA is composited over, the same flag in every command
// that composites: `--bg black|white`, with `--white-bg` kept as its alias.
struct BackgroundArg {
  std::string bg;  // "", "black" or "white"
  bool white = false;
  // The colour asked for, or "" when neither flag was given.
  std::string chosen() const;
};
void add_background_option(CLI::App& cmd, BackgroundArg& b, const std::string& default_text);
std::array<float, 3> background_rgb(const std::string& name);  // "black" or "white"

// `--video FILE.mp4 [--fps N]` of the renderers: the frames as H.264 too.
struct VideoArg {
  std::string path;
  int fps = 30;
};
void add_video_option(CLI::App& cmd, VideoArg& v);

// The training background a splat model's run recorded (`white_bg` in the
// config.json beside it): "white", "black", or "" when there is none.
std::string recorded_background(const std::filesystem::path& model);

}  // namespace px::cli
