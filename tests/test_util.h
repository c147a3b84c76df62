#pragma once
// Helpers shared by the tests.
#include <catch2/catch.hpp>

#include <unistd.h>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iterator>
#include <string>
#include <system_error>
#include <vector>

namespace px::test {

// ../shared/data beside the project, or $PX_DATA.
inline std::string data_dir() {
  const char* e = std::getenv("PX_DATA");
  return e ? e : PX_DATA_DIR;
}
inline std::string data(const std::string& rel) { return data_dir() + "/" + rel; }

// A fresh scratch folder under the system temp dir, removed when the test
// process exits (kept when PX_KEEP_SCRATCH is set, to look at after a failure).
inline std::filesystem::path scratch(const std::string& name) {
  struct Registry {
    std::vector<std::filesystem::path> dirs;
    ~Registry() {
      if (std::getenv("PX_KEEP_SCRATCH")) return;
      std::error_code ec;
      for (const auto& d : dirs) std::filesystem::remove_all(d, ec);
    }
  };
  static Registry registry;
  auto p = std::filesystem::temp_directory_path() / ("px-test-" + name + "-" + std::to_string(::getpid()));
  std::filesystem::create_directories(p);
  registry.dirs.push_back(p);
  return p;
}

// Compares arrays (anything with data() and size(): vectors, images, spans)
// element by element: |gpu[i] - ref[i]| <= tol + rel * |ref[i]|, NaN only
// where the reference is NaN. A mismatch reports how many differ, the first
// index and both values.
template <class A, class B>
void expect_near(const A& gpu, const B& ref, double tol, double rel = 0) {
  const size_t n = std::size(ref);
  REQUIRE(std::size(gpu) == n);
  const auto* g = std::data(gpu);
  const auto* r = std::data(ref);
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < n; ++i) {
    const double gi = double(g[i]), ri = double(r[i]);
    const bool ok = std::isnan(ri) ? std::isnan(gi) : std::abs(gi - ri) <= tol + rel * std::abs(ri);
    if (!ok && bad++ == 0) first = i;
  }
  if (bad) {
    INFO(bad << " of " << n << " differ by more than " << tol << " + " << rel << " |ref|; first at [" << first
             << "]: gpu " << double(g[first]) << ", ref " << double(r[first]));
    CHECK(bad == 0);
  } else {
    SUCCEED();
  }
}

}  // namespace px::test
