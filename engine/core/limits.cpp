#include "core/limits.h"

#include <cstdlib>

#include "core/error.h"
#include "core/log.h"

namespace px::limits {

uint64_t max_pixels() {
  static const uint64_t cap = [] {
    const char* e = std::getenv("PX_MAX_PIXELS");
    if (!e || !*e) return kDefaultMaxPixels;
    char* end = nullptr;
    unsigned long long v = std::strtoull(e, &end, 10);
    if (*end || v == 0) throw Error(std::string("PX_MAX_PIXELS: '") + e + "' is not a positive integer");
    return uint64_t(v);
  }();
  return cap;
}

void check_count(const std::string& file, const std::string& field, uint64_t count, uint64_t min_bytes,
                 uint64_t bytes_left) {
  if (min_bytes == 0) min_bytes = 1;
  if (count > bytes_left / min_bytes)
    fail(file, strf("%s: %llu records of at least %llu bytes do not fit the %llu bytes left (truncated, or a "
                    "false count)",
                    field.c_str(), (unsigned long long)count, (unsigned long long)min_bytes,
                    (unsigned long long)bytes_left));
}

void check_image_size(const std::string& file, const std::string& field, int64_t w, int64_t h) {
  if (w < 1 || h < 1 || w > kMaxSide || h > kMaxSide)
    fail(file, strf("%s: %lldx%lld is out of range (each side 1-%lld)", field.c_str(), (long long)w,
                    (long long)h, (long long)kMaxSide));
  if (uint64_t(w) * uint64_t(h) > max_pixels())
    fail(file, strf("%s: %lldx%lld is %.1f M pixels, over the %.1f M pixel cap (PX_MAX_PIXELS raises it)",
                    field.c_str(), (long long)w, (long long)h, double(w) * double(h) / 1e6,
                    double(max_pixels()) / 1e6));
}

}  // namespace px::limits
