#pragma once
// Helpers shared by the tests.
#include <cstdlib>
#include <filesystem>
#include <string>
#include <unistd.h>

namespace px::test {

// ../shared/data beside the project, or $PX_DATA.
inline std::string data_dir() {
  const char* e = std::getenv("PX_DATA");
  return e ? e : PX_DATA_DIR;
}
inline std::string data(const std::string& rel) { return data_dir() + "/" + rel; }

// A fresh scratch folder under the system temp dir, removed by the caller or the OS.
inline std::filesystem::path scratch(const std::string& name) {
  auto p = std::filesystem::temp_directory_path() / ("px-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::create_directories(p);
  return p;
}

}  // namespace px::test
