#pragma once
// Levelled logging to stderr. Results go to stdout; diagnostics never do.
// GCC 12 has no <format>, so messages are printf-style and compiler-checked.
#include <string>

namespace px {

// printf into a std::string.
std::string strf(const char* fmt, ...) __attribute__((format(printf, 1, 2)));

namespace log {
enum class Level { debug = 0, info = 1, warn = 2, error = 3, quiet = 4 };
void set_level(Level l);
Level level();
void debug(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
void info(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
void warn(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
void error(const char* fmt, ...) __attribute__((format(printf, 1, 2)));
}  // namespace log

}  // namespace px
