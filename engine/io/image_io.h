#pragma once
// Image files. Every reader throws px::Error naming the file and what is wrong;
// every writer writes atomically (temp file + rename).
//   PNG  8/16-bit, 1-4 channels (stb)      JPG  8-bit read/write (stb)
//   EXR  float, 1-4 channels (OpenEXR)     PFM  float, 1 or 3 channels (Middlebury)
//   PGM/PPM 8/16-bit read (stb)
#include <string>

#include "core/image.h"

namespace px::io {

// Size and channels of an stb-readable image from its header, with the same
// checks as the readers (the pixel cap, corrupt JPEG tables); no pixels decoded.
struct ImageInfo {
  int width = 0, height = 0, channels = 0;
};
ImageInfo read_image_info(const std::string& path);
// 8-bit image of any stb-readable format (16-bit files are scaled to 8 bits).
ImageU8 read_image_u8(const std::string& path, int want_channels = 0);
// 16-bit image (8-bit files are widened without scaling).
ImageU16 read_image_u16(const std::string& path, int want_channels = 0);
// Float image: EXR, PFM, or any stb format scaled to [0,1].
ImageF read_image_f(const std::string& path);

void write_png(const std::string& path, const ImageU8& im);
void write_png16(const std::string& path, const ImageU16& im);
void write_jpg(const std::string& path, const ImageU8& im, int quality = 95);

ImageF read_exr(const std::string& path);
// Channel names: Y for 1, YA for 2, RGB for 3, RGBA for 4.
void write_exr(const std::string& path, const ImageF& im);

// PFM: rows stored bottom to top; negative scale = little-endian. 1 or 3 channels.
ImageF read_pfm(const std::string& path);
void write_pfm(const std::string& path, const ImageF& im);

// Chooses the writer from the extension (.png .jpg .exr .pfm); floats to
// 8-bit formats are clamped from [0,1].
void write_image(const std::string& path, const ImageF& im);

}  // namespace px::io
