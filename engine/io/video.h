#pragma once
// MP4 (H.264, yuv420p) through Debian's libavcodec/libavformat: frames are
// encoded as they come into "<path>.tmp-<pid>", renamed into place by
// finish(); a writer destroyed unfinished removes its temp file.
#include <memory>
#include <string>

#include "core/image.h"

namespace px::io {

class VideoWriter {
 public:
  // fps > 0; crf: x264's constant quality (18: visually lossless).
  VideoWriter(const std::string& path, int fps = 30, int crf = 18);
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;
  // 8-bit gray, RGB or RGBA (alpha dropped); every frame the first one's
  // size. Odd sizes are padded by repeating the last row / column (4:2:0
  // needs even ones).
  void add(const ImageU8& frame);
  void finish();
  int frames() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace px::io
