// libFuzzer target for one px_io parser, chosen at build time by
// PX_FUZZ_TARGET (fuzz/CMakeLists.txt). The readers take paths, so each input
// is written to a file in /dev/shm first. px::Error is the expected answer to
// bad bytes; anything else (a crash, a sanitizer report, another exception,
// an allocation past libFuzzer's -rss_limit_mb) is a finding.
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "core/error.h"
#include "io/cameras.h"
#include "io/image_io.h"
#include "io/points_io.h"

namespace fs = std::filesystem;

namespace {

fs::path scratch() {
  static const fs::path d = [] {
    fs::path p = fs::path(fs::exists("/dev/shm") ? "/dev/shm" : fs::temp_directory_path()) /
                 ("px-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(p);
    return p;
  }();
  return d;
}

void put(const fs::path& p, const uint8_t* data, size_t n) {
  std::ofstream(p, std::ios::binary | std::ios::trunc)
      .write(reinterpret_cast<const char*>(data), std::streamsize(n));
}

// COLMAP models are three files: the input is split at its first two "\n--\n".
void put_three(const fs::path& dir, const char* const names[3], const uint8_t* data, size_t n) {
  std::string s(reinterpret_cast<const char*>(data), n);
  size_t a = s.find("\n--\n"), b = a == std::string::npos ? a : s.find("\n--\n", a + 4);
  std::string parts[3] = {s.substr(0, a), a == std::string::npos ? "" : s.substr(a + 4, b - a - 4),
                          b == std::string::npos ? "" : s.substr(b + 4)};
  for (int i = 0; i < 3; ++i) std::ofstream(dir / names[i], std::ios::binary | std::ios::trunc) << parts[i];
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t n) {
  const std::string t = PX_FUZZ_TARGET;
  const fs::path d = scratch();
  try {
    if (t == "ply" || t == "pcd" || t == "las" || t == "e57") {
      const fs::path p = d / ("in." + t);
      put(p, data, n);
      px::io::read_points(p.string());
    } else if (t == "png" || t == "jpg" || t == "pgm") {
      const fs::path p = d / ("in." + t);
      put(p, data, n);
      px::io::read_image_u8(p.string());
    } else if (t == "pfm" || t == "exr") {
      const fs::path p = d / ("in." + t);
      put(p, data, n);
      px::io::read_image_f(p.string());
    } else if (t == "transforms") {
      const fs::path p = d / "transforms.json";
      put(p, data, n);
      px::io::read_transforms_json(p.string());
    } else if (t == "colmap_text") {
      static const char* const names[3] = {"cameras.txt", "images.txt", "points3D.txt"};
      put_three(d, names, data, n);
      px::io::read_colmap_text(d.string());
    } else if (t == "colmap_bin") {
      static const char* const names[3] = {"cameras.bin", "images.bin", "points3D.bin"};
      put_three(d, names, data, n);
      px::io::read_colmap_binary(d.string());
    }
  } catch (const px::Error&) {}
  return 0;
}
