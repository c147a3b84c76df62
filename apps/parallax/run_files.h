#pragma once
// Files a training command writes into its --out folder (nerf and splat).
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

}  // namespace px::cli
