#include "run_files.h"

#include <fcntl.h>
#include <stdio.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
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
    close_checked(f, p.string());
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

void write_checkpoint(const fs::path& out, const std::function<void(const fs::path&)>& write) {
  const fs::path final_dir = out / "checkpoint";
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(out, ec))
    if (e.path().filename().string().rfind("checkpoint.tmp-", 0) == 0) fs::remove_all(e.path(), ec);
  const fs::path tmp = out / ("checkpoint.tmp-" + std::to_string(::getpid()));
  try {
    fs::create_directories(tmp);
    write(tmp);
    if (!fs::exists(final_dir)) {
      if (::rename(tmp.c_str(), final_dir.c_str()) != 0)
        fail(final_dir.string(),
             std::string("cannot rename the checkpoint into place: ") + std::strerror(errno));
    } else if (::renameat2(AT_FDCWD, tmp.c_str(), AT_FDCWD, final_dir.c_str(), RENAME_EXCHANGE) != 0) {
      // No RENAME_EXCHANGE on this file system: the previous one steps aside first
      // (find_resume looks there when the kill came between the two renames).
      const fs::path old = out / ("checkpoint.old-" + std::to_string(::getpid()));
      if (::rename(final_dir.c_str(), old.c_str()) != 0 || ::rename(tmp.c_str(), final_dir.c_str()) != 0)
        fail(final_dir.string(),
             std::string("cannot rename the checkpoint into place: ") + std::strerror(errno));
      fs::remove_all(old, ec);
    }
    fs::remove_all(tmp, ec);  // the previous checkpoint, swapped out
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
}

Resume find_resume(const std::string& arg, const std::string& model_name) {
  Resume r;
  fs::path p = arg;
  if (!fs::exists(p)) fail(arg, "--resume: no such file or folder");
  if (fs::is_directory(p)) {
    if (!fs::exists(p / "state.json")) {
      fs::path ck = p / "checkpoint";
      std::error_code ec;
      if (!fs::exists(ck))  // killed between the two renames of write_checkpoint's fallback
        for (const auto& e : fs::directory_iterator(p, ec))
          if (e.path().filename().string().rfind("checkpoint.old-", 0) == 0) ck = e.path();
      if (!fs::exists(ck / "state.json"))
        fail(arg, "--resume: neither a checkpoint folder (state.json) nor a run folder with a checkpoint/");
      p = ck;
    }
    r.dir = p;
    r.model = p / model_name;
    try {
      r.state = nlohmann::json::parse(read_text(p / "state.json"));
    } catch (const nlohmann::json::exception& e) {
      fail((p / "state.json").string(), std::string("not valid JSON: ") + e.what());
    }
    if (!fs::exists(r.model)) fail(r.model.string(), "missing from the checkpoint");
  } else {
    r.model = p;
  }
  return r;
}

}  // namespace px::cli
