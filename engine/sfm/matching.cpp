#include "sfm/matching.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "core/log.h"
#include "gpu/stream.h"
#include "sfm/sfm_interface.h"

namespace px::sfm {

namespace {

// Results per submit: enough pairs to amortise it, little enough to bound memory.
constexpr uint64_t kBatchQueries = 1 << 20;

// COLMAP's angle between two uint8 descriptors from their dot product, in float as COLMAP.
float angle(uint32_t dot) { return std::acos(std::min(float(dot) * (1.0f / (512.0f * 512.0f)), 1.0f)); }

// The match of one query, or -1.
int64_t one_way(const Neighbours& n, const MatchOptions& opt) {
  if (n.index == ~0u) return -1;
  const float best = angle(n.best);
  if (best > float(opt.max_distance)) return -1;
  if (best >= float(opt.max_ratio) * angle(n.second)) return -1;
  return n.index;
}

std::vector<Neighbours> to_neighbours(const uint32_t* r, size_t n) {
  std::vector<Neighbours> out(n);
  for (size_t i = 0; i < n; ++i) out[i] = {r[4 * i], r[4 * i + 1], r[4 * i + 2]};
  return out;
}

}  // namespace

void MatchOptions::check() const {
  check_option(max_ratio > 0 && max_ratio <= 1, "max_ratio", "must be in (0, 1]");
  check_option(max_distance > 0 && std::isfinite(max_distance), "max_distance", "must be positive");
}

std::vector<ImagePair> exhaustive_pairs(uint32_t n, uint32_t block_size) {
  check_option(block_size >= 1, "block_size", "must be at least 1");
  std::vector<ImagePair> pairs;
  for (uint32_t b1 = 0; b1 < n; b1 += block_size)
    for (uint32_t b2 = b1; b2 < n; b2 += block_size)
      for (uint32_t i = b1; i < std::min(n, b1 + block_size); ++i)
        for (uint32_t j = std::max(b2, i + 1); j < std::min(n, b2 + block_size); ++j) pairs.push_back({i, j});
  return pairs;
}

std::vector<ImagePair> sequential_pairs(uint32_t n, uint32_t overlap) {
  std::vector<ImagePair> pairs;
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t j = i + 1; j < n && j <= i + overlap; ++j) pairs.push_back({i, j});
  return pairs;
}

std::vector<ImagePair> read_pair_list(const std::string& path, const std::vector<std::string>& names) {
  std::ifstream f(path);
  if (!f) fail(path, "cannot open the pair list");
  std::unordered_map<std::string, uint32_t> index;
  for (uint32_t i = 0; i < names.size(); ++i) index[names[i]] = i;
  std::vector<ImagePair> pairs;
  std::string line;
  for (int no = 1; std::getline(f, line); ++no) {
    std::istringstream ls(line);
    std::string a, b;
    if (!(ls >> a) || a[0] == '#') continue;
    const std::string where = path + ":" + std::to_string(no);
    if (!(ls >> b)) fail(where, "expected two image names");
    const auto ia = index.find(a), ib = index.find(b);
    if (ia == index.end()) fail(where, "unknown image " + a);
    if (ib == index.end()) fail(where, "unknown image " + b);
    if (ia->second == ib->second) fail(where, "an image paired with itself: " + a);
    pairs.push_back({ia->second, ib->second});
  }
  return pairs;
}

std::vector<Match> select_matches(std::span<const Neighbours> a_to_b, std::span<const Neighbours> b_to_a,
                                  const MatchOptions& opt) {
  std::vector<Match> out;
  for (size_t i = 0; i < a_to_b.size(); ++i) {
    const int64_t j = one_way(a_to_b[i], opt);
    if (j < 0 || (opt.cross_check && one_way(b_to_a[j], opt) != int64_t(i))) continue;
    out.push_back({uint32_t(i), uint32_t(j)});
  }
  return out;
}

std::vector<Neighbours> neighbours_cpu(const FeatureSet& query, const FeatureSet& db) {
  std::vector<Neighbours> out(query.size());
  for (size_t i = 0; i < query.size(); ++i) {
    Neighbours& n = out[i];
    for (size_t j = 0; j < db.size(); ++j) {
      uint32_t dot = 0;
      for (int k = 0; k < 128; ++k) dot += uint32_t(query.descriptor(i)[k]) * db.descriptor(j)[k];
      if (dot > n.best) n.second = n.best, n.best = dot, n.index = uint32_t(j);
      else if (dot > n.second) n.second = dot;
    }
  }
  return out;
}

std::vector<Match> match_cpu(const FeatureSet& a, const FeatureSet& b, const MatchOptions& opt) {
  opt.check();
  const auto ab = neighbours_cpu(a, b);
  return select_matches(ab, opt.cross_check ? neighbours_cpu(b, a) : std::vector<Neighbours>{}, opt);
}

Matcher::Matcher(gpu::Context& ctx, MatchOptions options, uint32_t cache_images)
    : ctx_(ctx), opt_(options), cache_images_(std::max(2u, cache_images)) {
  opt_.check();
  sg_ = ctx.features().subgroup_size;
  if (sg_ < 4 || sg_ > 128 || (sg_ & (sg_ - 1)))
    throw Error(strf("matching: subgroup size %u unsupported (needs a power of two in 4..128)", sg_));
}

const gpu::Buffer& Matcher::descriptors(gpu::Stream& s, uint32_t image, const FeatureSet& f) {
  auto it = cache_.find(image);
  if (it == cache_.end()) {
    if (cache_.size() >= cache_images_) {
      auto lru = std::min_element(cache_.begin(), cache_.end(),
                                  [](const auto& a, const auto& b) { return a.second.used < b.second.used; });
      s.retire(std::move(lru->second.desc));  // recorded commands may still read it
      cache_.erase(lru);
    }
    Cached c{gpu::Buffer(ctx_, std::max<uint64_t>(16, f.descriptors.size())), 0};
    c.desc.upload(f.descriptors);
    it = cache_.emplace(image, std::move(c)).first;
  }
  it->second.used = ++clock_;
  return it->second.desc;
}

std::vector<Match> Matcher::match(const FeatureSet& a, const FeatureSet& b) {
  const FeatureSet* sets[2] = {&a, &b};
  const ImagePair pair{0, 1};
  cache_.clear();  // indices 0 and 1 name these two sets only
  auto out = std::move(run(sets, {&pair, 1})[0]);
  cache_.clear();
  return out;
}

std::vector<std::vector<Match>> Matcher::match_pairs(std::span<const FeatureSet> images,
                                                     std::span<const ImagePair> pairs) {
  std::vector<const FeatureSet*> sets;
  for (const FeatureSet& f : images) sets.push_back(&f);
  return run(sets, pairs);
}

std::vector<std::vector<Match>> Matcher::run(std::span<const FeatureSet* const> images,
                                             std::span<const ImagePair> pairs) {
  for (const FeatureSet* f : images)
    if (f->descriptors.size() != f->size() * 128)
      throw Error("matching: descriptors do not match the keypoints");
  auto k = ctx_.kernel(shaderio::kMatchNn, {{PX_SPEC_MATCH_SG, sg_}}, sg_);
  const uint64_t per_group = uint64_t(sg_) * PX_MATCH_QB;
  std::vector<std::vector<Match>> out(pairs.size());
  gpu::Stream s(ctx_);
  for (size_t first = 0; first < pairs.size();) {
    // One batch: both directions of as many pairs as fit kBatchQueries results.
    size_t last = first;
    uint64_t rows = 0;
    std::vector<uint64_t> offset;
    while (last < pairs.size()) {
      const auto [i, j] = pairs[last];
      if (i >= images.size() || j >= images.size())
        throw Error("matching: a pair names an image beyond the list");
      const uint64_t n = images[i]->size() + (opt_.cross_check ? images[j]->size() : 0);
      if (last > first && rows + n > kBatchQueries) break;
      offset.push_back(rows);
      rows += n;
      ++last;
    }
    gpu::ensure_size(s, result_, std::max<uint64_t>(16, rows * 16));
    for (size_t p = first; p < last; ++p) {
      const auto [i, j] = pairs[p];
      const FeatureSet &a = *images[i], &b = *images[j];
      if (a.size() == 0 || b.size() == 0) continue;
      const uint64_t da = descriptors(s, i, a).address(), db = descriptors(s, j, b).address();
      auto run = [&](uint64_t q, uint32_t nq, uint64_t d, uint32_t nd, uint64_t row) {
        s.dispatch_groups(k, gpu::grid_1d(ctx_, (nq + per_group - 1) / per_group), {},
                          shaderio::MatchPush{q, d, result_.addr<uint32_t>(4 * row, 4ull * nq), nq, nd});
      };
      run(da, uint32_t(a.size()), db, uint32_t(b.size()), offset[p - first]);
      if (opt_.cross_check) run(db, uint32_t(b.size()), da, uint32_t(a.size()), offset[p - first] + a.size());
    }
    s.submit_and_wait();
    const auto r = result_.download<uint32_t>(4 * rows);
    for (size_t p = first; p < last; ++p) {
      const FeatureSet &a = *images[pairs[p].first], &b = *images[pairs[p].second];
      if (a.size() == 0 || b.size() == 0) continue;
      const uint32_t* base = r.data() + 4 * offset[p - first];
      const auto ab = to_neighbours(base, a.size());
      const auto ba =
          opt_.cross_check ? to_neighbours(base + 4 * a.size(), b.size()) : std::vector<Neighbours>{};
      out[p] = select_matches(ab, ba, opt_);
    }
    first = last;
  }
  return out;
}

}  // namespace px::sfm
