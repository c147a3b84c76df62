#pragma once
// Feature tracks: the connected components of the verified matches between
// images (union-find over (image, keypoint) nodes). A component that holds
// two keypoints of one image is ambiguous there: those observations are
// dropped and the rest of the track kept, if it still spans two images.
#include <cstdint>
#include <unordered_map>
#include <vector>

#include "sfm/types.h"

namespace px::sfm {

// The inlier matches of one verified image pair (image1 < image2 not required).
struct VerifiedPair {
  uint32_t image1 = 0, image2 = 0;
  std::vector<Match> inliers;
};

struct Tracks {
  std::vector<std::vector<TrackElement>> tracks;  // elements sorted by image id
  // (image id, keypoint) -> track index; keypoints without a track are absent.
  std::unordered_map<uint64_t, uint32_t> of;
  static uint64_t key(uint32_t image, uint32_t point2D) { return uint64_t(image) << 32 | point2D; }
  int64_t track_of(uint32_t image, uint32_t point2D) const {
    auto it = of.find(key(image, point2D));
    return it == of.end() ? -1 : int64_t(it->second);
  }
};

Tracks build_tracks(const std::vector<VerifiedPair>& pairs);

}  // namespace px::sfm
