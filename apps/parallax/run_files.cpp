#include "run_files.h"

#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"

namespace px::cli {
namespace fs = std::filesystem;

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
