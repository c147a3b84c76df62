#include "core/fs.h"

#include <glob.h>
#include <unistd.h>

#include <algorithm>
#include <fstream>

#include "core/error.h"

namespace px {

void write_atomic(const std::filesystem::path& path,
                  const std::function<void(const std::filesystem::path&)>& write) {
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(getpid());
  try {
    write(tmp);
    std::filesystem::rename(tmp, path);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
}

std::vector<uint8_t> read_file(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path.string() + ": cannot open file");
  f.seekg(0, std::ios::end);
  std::streamoff n = f.tellg();
  if (n < 0) throw Error(path.string() + ": cannot read file");
  f.seekg(0);
  std::vector<uint8_t> bytes(static_cast<size_t>(n));
  if (n && !f.read(reinterpret_cast<char*>(bytes.data()), n)) throw Error(path.string() + ": read failed");
  return bytes;
}

std::string read_text(const std::filesystem::path& path) {
  auto b = read_file(path);
  return std::string(b.begin(), b.end());
}

std::vector<std::filesystem::path> glob_paths(const std::string& pattern) {
  glob_t g{};
  int rc = ::glob(pattern.c_str(), 0, nullptr, &g);
  std::vector<std::filesystem::path> out;
  if (rc == 0)
    for (size_t i = 0; i < g.gl_pathc; ++i) out.emplace_back(g.gl_pathv[i]);
  globfree(&g);
  if (out.empty()) throw Error(pattern + ": no files match");
  std::sort(out.begin(), out.end());
  return out;
}

}  // namespace px
