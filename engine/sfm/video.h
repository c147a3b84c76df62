#pragma once
// Frames from a video for `parallax sfm --video FILE --fps N` (libavformat /
// libavcodec / libswscale): decoded, picked by presentation timestamp at the
// requested rate (the first frame at or after each multiple of 1/fps from the
// stream's start; a rate above the video's gives every frame once), converted
// to RGB8 and written atomically as OUT/frame_000001.jpg (or .png), numbered
// from 1 in order.
#include <string>
#include <vector>

namespace px::sfm {

struct VideoOptions {
  double fps = 2;           // frames kept per second of video; 0: every frame
  std::string ext = "jpg";  // jpg or png
  int jpg_quality = 95;
  int max_frames = 0;  // 0: no limit
  void check() const;  // throws px::Error naming the option
};

// Writes the frames into `out_dir` (created) and returns their paths in order.
// A missing, unreadable or undecodable file is a px::Error naming it.
std::vector<std::string> extract_frames(const std::string& video, const std::string& out_dir,
                                        const VideoOptions& opt = {});

}  // namespace px::sfm
