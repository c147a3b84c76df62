#pragma once
// Descriptor matching on the GPU (COLMAP's brute-force matcher) and the image
// pairs to match. Distances are COLMAP's: the angle acos(d1 . d2 / 512^2)
// between uint8 descriptors. A query's nearest neighbour is its match when
// that angle is at most max_distance and below max_ratio times the second
// nearest's (Lowe's ratio test, on angles as COLMAP; equal neighbours fail
// it); with cross_check, i1 -> i2 is kept only if i2's match in the first set
// (under the same tests) is i1. Ties go to the lower index; matches are
// ordered by i1. Results are identical on every device and to match_cpu.
#include <cstdint>
#include <span>
#include <string>
#include <unordered_map>
#include <utility>
#include <vector>

#include "gpu/buffer.h"
#include "gpu/context.h"
#include "gpu/stream.h"
#include "sfm/types.h"

namespace px::sfm {

struct MatchOptions {
  double max_ratio = 0.8;
  double max_distance = 0.7;  // radians between the normalised descriptors
  bool cross_check = true;
  void check() const;
};

// Indices of two images, first < second for the generated lists.
using ImagePair = std::pair<uint32_t, uint32_t>;

// All pairs of n images, block by block (block_size images a block): a Matcher
// holding two blocks uploads each image once per pair of blocks.
std::vector<ImagePair> exhaustive_pairs(uint32_t n, uint32_t block_size = 50);
// Each image with the next `overlap` images.
std::vector<ImagePair> sequential_pairs(uint32_t n, uint32_t overlap = 10);
// COLMAP's pair list: "name1 name2" per line; blank lines and '#' comments are
// skipped. An unknown name or a short line is a px::Error naming file and line.
std::vector<ImagePair> read_pair_list(const std::string& path, const std::vector<std::string>& names);

// The nearest and second-nearest neighbour of each query by dot product
// (the largest first; index ~0u when every dot product is 0).
struct Neighbours {
  uint32_t best = 0, second = 0, index = ~0u;
};
// The matches from both directions' neighbours (b_to_a unused without cross_check).
std::vector<Match> select_matches(std::span<const Neighbours> a_to_b, std::span<const Neighbours> b_to_a,
                                  const MatchOptions& opt);
// The CPU reference: integer dot products in plain loops.
std::vector<Neighbours> neighbours_cpu(const FeatureSet& query, const FeatureSet& db);
std::vector<Match> match_cpu(const FeatureSet& a, const FeatureSet& b, const MatchOptions& opt);

class Matcher {
 public:
  // cache_images: descriptor sets kept on the device between pairs (least recently used go first).
  explicit Matcher(gpu::Context& ctx, MatchOptions options = {}, uint32_t cache_images = 100);

  std::vector<Match> match(const FeatureSet& a, const FeatureSet& b);
  // The matches of each pair of `images`, in the order of `pairs`, a batch of pairs per submit.
  std::vector<std::vector<Match>> match_pairs(std::span<const FeatureSet> images,
                                              std::span<const ImagePair> pairs);
  const MatchOptions& options() const { return opt_; }

 private:
  struct Cached {
    gpu::Buffer desc;  // [n][8] uvec4
    uint64_t used = 0;
  };
  std::vector<std::vector<Match>> run(std::span<const FeatureSet* const> images,
                                      std::span<const ImagePair> pairs);
  const gpu::Buffer& descriptors(gpu::Stream& s, uint32_t image, const FeatureSet& f);
  gpu::Context& ctx_;
  MatchOptions opt_;
  uint32_t sg_, cache_images_;
  uint64_t clock_ = 0;
  std::unordered_map<uint32_t, Cached> cache_;
  gpu::Buffer result_;  // per batch: [sum of query counts] uvec4
};

}  // namespace px::sfm
