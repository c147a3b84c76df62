#pragma once
// `parallax bench points`: the lidar-pair pipeline of issue 6, ours and
// Open3D (python3-open3d, when importable) in the same run.
#include <nlohmann/json.hpp>
#include <string>

namespace px::bench {

// data_dir: folder with source.ply, target.ply, T_target_source.txt.
// Returns {"machine":..., "steps": {step: {"ours": {...}, "open3d": {...}, "speedup": x}}}.
nlohmann::json run_points_bench(const std::string& data_dir, int reps, bool with_peers);
// Side-by-side table for the terminal.
std::string format_points_bench(const nlohmann::json& r);

}  // namespace px::bench
