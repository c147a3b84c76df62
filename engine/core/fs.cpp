#include "core/fs.h"

#include <fcntl.h>
#include <glob.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/signals.h"

namespace px {

void write_atomic(const std::filesystem::path& path,
                  const std::function<void(const std::filesystem::path&)>& write) {
  std::filesystem::path tmp = path;
  tmp += ".tmp-" + std::to_string(getpid());
  const int slot = register_temp(tmp);  // a signal removes it
  try {
    write(tmp);
    std::error_code ec;
    std::filesystem::rename(tmp, path, ec);
    if (ec) fail(path.string(), "cannot rename the finished file into place: " + ec.message());
    unregister_temp(slot);
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    unregister_temp(slot);
    throw;
  }
}

namespace {
std::string reason(int err) { return err ? std::string(": ") + std::strerror(err) : std::string(); }
}  // namespace

void close_checked(std::ofstream& f, const std::string& name) {
  errno = 0;
  if (f.is_open()) f.close();  // flushes; a failed flush or close sets failbit
  if (f.fail()) fail(name, "write failed" + reason(errno));
}

void write_bytes(const std::filesystem::path& path, const void* data, size_t n, const std::string& name) {
  int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
  if (fd < 0) fail(name, "cannot open for writing" + reason(errno));
  const char* p = static_cast<const char*>(data);
  while (n) {
    ssize_t w = ::write(fd, p, n);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      int e = w < 0 ? errno : ENOSPC;
      ::close(fd);
      fail(name, "write failed" + reason(e));
    }
    p += w, n -= size_t(w);
  }
  if (::close(fd) != 0) fail(name, "write failed" + reason(errno));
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
