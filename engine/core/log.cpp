#include "core/log.h"

#include <atomic>
#include <cstdarg>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace px {

static std::string vstrf(const char* fmt, va_list ap) {
  va_list ap2;
  va_copy(ap2, ap);
  int n = std::vsnprintf(nullptr, 0, fmt, ap2);
  va_end(ap2);
  std::string s(n > 0 ? n : 0, '\0');
  if (n > 0) std::vsnprintf(s.data(), n + 1, fmt, ap);
  return s;
}

std::string strf(const char* fmt, ...) {
  va_list ap;
  va_start(ap, fmt);
  std::string s = vstrf(fmt, ap);
  va_end(ap);
  return s;
}

namespace log {
namespace {
Level initial_level() {
  const char* e = std::getenv("PX_LOG");
  if (!e) return Level::info;
  if (!std::strcmp(e, "debug")) return Level::debug;
  if (!std::strcmp(e, "warn")) return Level::warn;
  if (!std::strcmp(e, "error")) return Level::error;
  if (!std::strcmp(e, "quiet")) return Level::quiet;
  return Level::info;
}
std::atomic<Level> g_level{initial_level()};

void emit(Level l, const char* tag, const char* fmt, va_list ap) {
  if (l < g_level.load()) return;
  std::string s = vstrf(fmt, ap);
  std::fprintf(stderr, "%s%s\n", tag, s.c_str());
}
}  // namespace

void set_level(Level l) { g_level = l; }
Level level() { return g_level; }

#define PX_LOG_FN(name, lvl, tag)   \
  void name(const char* fmt, ...) { \
    va_list ap;                     \
    va_start(ap, fmt);              \
    emit(lvl, tag, fmt, ap);        \
    va_end(ap);                     \
  }
PX_LOG_FN(debug, Level::debug, "[debug] ")
PX_LOG_FN(info, Level::info, "")
PX_LOG_FN(warn, Level::warn, "warning: ")
PX_LOG_FN(error, Level::error, "error: ")
#undef PX_LOG_FN
}  // namespace log

}  // namespace px
