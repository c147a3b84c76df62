#pragma once
// What the engine will allocate from an input's header before it has seen
// the data. A reader checks every count and size a header claims here, so a
// small file cannot ask for gigabytes: counts against the bytes the file has
// left, image sizes against a pixel cap. A claim past a limit is bad input
// (px::Error naming the file and the field).
#include <cstdint>
#include <string>

namespace px::limits {

// Largest image a reader decodes or a size option asks for: 100 M pixels
// (10000 x 10000, 1.6 GB as RGBA float). PX_MAX_PIXELS=N raises or lowers it.
inline constexpr uint64_t kDefaultMaxPixels = 100'000'000;
uint64_t max_pixels();

// Largest side of an image (any reader, any size option).
inline constexpr int64_t kMaxSide = 1 << 16;

// `count` records of at least `min_bytes` each (min_bytes >= 1) must fit the
// `bytes_left` of the file; no multiplication that can overflow.
void check_count(const std::string& file, const std::string& field, uint64_t count, uint64_t min_bytes,
                 uint64_t bytes_left);

// A w x h image: each side 1..kMaxSide and w * h at most max_pixels().
void check_image_size(const std::string& file, const std::string& field, int64_t w, int64_t h);

}  // namespace px::limits
