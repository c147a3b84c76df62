#include "sfm/tracks.h"

#include <algorithm>
#include <map>
#include <numeric>

namespace px::sfm {

Tracks build_tracks(const std::vector<VerifiedPair>& pairs) {
  // Dense node ids for every matched (image, keypoint), in first-seen order.
  std::unordered_map<uint64_t, uint32_t> node;
  std::vector<uint64_t> keys;
  auto id = [&](uint32_t image, uint32_t kp) {
    auto [it, fresh] = node.try_emplace(Tracks::key(image, kp), uint32_t(keys.size()));
    if (fresh) keys.push_back(it->first);
    return it->second;
  };
  std::vector<std::pair<uint32_t, uint32_t>> edges;
  for (const VerifiedPair& p : pairs)
    for (const Match& m : p.inliers) edges.push_back({id(p.image1, m.i1), id(p.image2, m.i2)});

  std::vector<uint32_t> parent(keys.size());
  std::iota(parent.begin(), parent.end(), 0u);
  auto find = [&](uint32_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (auto [a, b] : edges) {
    uint32_t ra = find(a), rb = find(b);
    if (ra != rb) parent[std::max(ra, rb)] = std::min(ra, rb);  // smallest root: deterministic
  }

  // Components in order of their root (first-seen order), elements by (image, keypoint).
  std::map<uint32_t, std::vector<uint64_t>> comps;
  for (uint32_t i = 0; i < keys.size(); ++i) comps[find(i)].push_back(keys[i]);
  Tracks out;
  for (auto& [root, members] : comps) {
    std::sort(members.begin(), members.end());
    std::vector<TrackElement> track;
    for (size_t i = 0; i < members.size();) {
      size_t j = i;
      while (j < members.size() && members[j] >> 32 == members[i] >> 32) ++j;
      if (j - i == 1) track.push_back({uint32_t(members[i] >> 32), uint32_t(members[i])});
      i = j;
    }
    if (track.size() < 2) continue;
    for (const TrackElement& e : track)
      out.of[Tracks::key(e.image_id, e.point2D_idx)] = uint32_t(out.tracks.size());
    out.tracks.push_back(std::move(track));
  }
  return out;
}

}  // namespace px::sfm
