// Descriptor matching: the GPU against the CPU brute force on awkward sizes
// (identical matches), the ratio / distance / cross-check semantics, bit-identical
// reruns, pair generation and pair lists, and SIFT features of a rotated image.
#include <algorithm>
#include <catch2/catch.hpp>
#include <fstream>
#include <random>
#include <set>

#include "core/error.h"
#include "sfm/matching.h"
#include "sfm/sift.h"
#include "synth.h"
#include "test_util.h"

using namespace px;
using namespace px::sfm;

namespace {

// A random descriptor like SIFT's: skewed non-negative values, L2 norm ~512.
std::array<uint8_t, 128> random_descriptor(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(0, 1);
  std::array<double, 128> v;
  double n2 = 0;
  for (double& x : v) x = std::pow(u(rng), 3), n2 += x * x;
  std::array<uint8_t, 128> d;
  for (int k = 0; k < 128; ++k) d[k] = uint8_t(std::min(255.0, std::round(512 * v[k] / std::sqrt(n2))));
  return d;
}

std::vector<std::array<uint8_t, 128>> random_base(size_t n, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<std::array<uint8_t, 128>> b(n);
  for (auto& d : b) d = random_descriptor(rng);
  return b;
}

// n descriptors: the first `shared` are noisy copies of distinct `base` rows
// (so they have true matches), the rest random.
FeatureSet random_features(const std::vector<std::array<uint8_t, 128>>& base, size_t n, size_t shared,
                           unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> noise(-6, 6);
  std::vector<size_t> order(base.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::shuffle(order.begin(), order.end(), rng);
  FeatureSet f;
  for (size_t i = 0; i < n; ++i) {
    f.keypoints.push_back({float(i), 0, 1, 0});
    const auto d = i < shared ? base[order[i]] : random_descriptor(rng);
    for (int k = 0; k < 128; ++k)
      f.descriptors.push_back(uint8_t(std::clamp(d[k] + (i < shared ? noise(rng) : 0), 0, 255)));
  }
  return f;
}

// Descriptors from (dimension, value) lists.
FeatureSet from_rows(const std::vector<std::vector<std::pair<int, uint8_t>>>& rows) {
  FeatureSet f;
  for (const auto& r : rows) {
    f.keypoints.push_back({});
    std::vector<uint8_t> d(128, 0);
    for (auto [k, v] : r) d[k] = v;
    f.descriptors.insert(f.descriptors.end(), d.begin(), d.end());
  }
  return f;
}

bool same(const std::vector<Match>& a, const std::vector<Match>& b) {
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(),
                                            [](Match x, Match y) { return x.i1 == y.i1 && x.i2 == y.i2; });
}

}  // namespace

TEST_CASE("match options and pair lists are checked", "[match]") {
  MatchOptions o;
  CHECK_NOTHROW(o.check());
  o.max_ratio = 1.5;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("max_ratio"));
  o = MatchOptions{};
  o.max_distance = 0;
  CHECK_THROWS_WITH(o.check(), Catch::Contains("max_distance"));

  // Exhaustive: every pair once, block by block.
  const auto ex = exhaustive_pairs(23, 5);
  CHECK(ex.size() == 23 * 22 / 2);
  CHECK(std::set<ImagePair>(ex.begin(), ex.end()).size() == ex.size());
  for (auto [i, j] : ex) CHECK(i < j);
  CHECK(ex[0] == ImagePair{0, 1});
  CHECK(ex[10] == ImagePair{0, 5});  // block 0 with itself is 10 pairs, then block 0 with block 1
  const auto sq = sequential_pairs(12, 10);
  CHECK(sq.size() == 10 + 10 + 9 + 8 + 7 + 6 + 5 + 4 + 3 + 2 + 1);
  CHECK(sequential_pairs(5, 1) == std::vector<ImagePair>{{0, 1}, {1, 2}, {2, 3}, {3, 4}});

  const auto dir = test::scratch("pairs");
  const std::string path = (dir / "pairs.txt").string();
  std::ofstream(path) << "# COLMAP pairs\na.jpg b.jpg\n\nc.jpg a.jpg\n";
  const std::vector<std::string> names = {"a.jpg", "b.jpg", "c.jpg"};
  CHECK(read_pair_list(path, names) == std::vector<ImagePair>{{0, 1}, {2, 0}});
  std::ofstream(path) << "a.jpg b.jpg\na.jpg d.jpg\n";
  CHECK_THROWS_WITH(read_pair_list(path, names), Catch::Contains(path + ":2") && Catch::Contains("d.jpg"));
  std::ofstream(path) << "a.jpg\n";
  CHECK_THROWS_WITH(read_pair_list(path, names), Catch::Contains(path + ":1"));
  CHECK_THROWS_AS(read_pair_list((dir / "missing.txt").string(), names), Error);
  std::filesystem::remove_all(dir);
}

TEST_CASE("matching semantics: ratio test, distance, cross check, ties", "[match]") {
  // 255 in four dimensions: norm 510, so an identical pair is 0.125 rad apart.
  auto four = [](int k0, uint8_t v = 255) {
    return std::vector<std::pair<int, uint8_t>>{{k0, v}, {k0 + 1, v}, {k0 + 2, v}, {k0 + 3, v}};
  };
  auto with = [](std::vector<std::pair<int, uint8_t>> r, int k, uint8_t v) {
    r.push_back({k, v});
    return r;
  };
  // Query 0 equals db 0. Query 1 is as close to db 1 as to db 2: the ratio test fails.
  // Query 2 is 0.37 rad from db 0, but db 0's nearest is query 0: only the cross check drops it.
  const FeatureSet q = from_rows({four(0), four(4), with(four(0, 240), 10, 90)});
  const FeatureSet d = from_rows({four(0),
                                  {{4, 255}, {5, 255}, {6, 255}, {8, 255}},
                                  {{5, 255}, {6, 255}, {7, 255}, {9, 255}},
                                  four(10)});
  MatchOptions o;
  CHECK(same(match_cpu(q, d, o), {{0, 0}}));
  o.cross_check = false;
  CHECK(same(match_cpu(q, d, o), {{0, 0}, {2, 0}}));
  o.max_ratio = 1.0;  // equal neighbours still fail (best >= ratio * second)
  CHECK(same(match_cpu(q, d, o), {{0, 0}, {2, 0}}));
  o.max_distance = 0.2;
  CHECK(same(match_cpu(q, d, o), {{0, 0}}));
  // Ties go to the lower index.
  const auto n =
      neighbours_cpu(from_rows({{{0, 100}, {1, 100}}}), from_rows({{{1, 100}}, {{1, 100}}, {{0, 100}}}));
  CHECK(n[0].index == 0);
  CHECK(n[0].best == n[0].second);
  // The GPU agrees on all of it.
  Matcher gpu_m(gpu::default_context(), MatchOptions{});
  CHECK(same(gpu_m.match(q, d), {{0, 0}}));
}

TEST_CASE("GPU matching equals the CPU brute force on awkward sizes, bit for bit", "[match][gpu]") {
  const auto base = random_base(1500, 1);
  std::vector<FeatureSet> sets;
  for (size_t n : {size_t(0), size_t(1), size_t(7), size_t(1025)})
    sets.push_back(random_features(base, n, n * 3 / 4, unsigned(n + 3)));
  sets.push_back(random_features(base, 1025, 900, 99));
  for (bool cross : {true, false}) {
    MatchOptions o;
    o.cross_check = cross;
    Matcher m(gpu::default_context(), o);
    for (size_t i = 0; i < sets.size(); ++i)
      for (size_t j = 0; j < sets.size(); ++j) {
        INFO(sets[i].size() << " x " << sets[j].size() << " cross " << cross);
        const auto want = match_cpu(sets[i], sets[j], o);
        const auto got = m.match(sets[i], sets[j]);
        REQUIRE(same(got, want));
        if (sets[i].size() == 1025 && sets[j].size() == 1025) CHECK(got.size() > 400);  // ~461 shared rows
      }
  }
  // Many pairs in one batch, with a cache too small for all images: the same as pair by pair.
  Matcher small(gpu::default_context(), MatchOptions{}, 2);
  const auto pairs = exhaustive_pairs(uint32_t(sets.size()), 2);
  const auto all = small.match_pairs(sets, pairs), again = small.match_pairs(sets, pairs);
  for (size_t p = 0; p < pairs.size(); ++p) {
    CHECK(same(all[p], match_cpu(sets[pairs[p].first], sets[pairs[p].second], MatchOptions{})));
    CHECK(same(all[p], again[p]));
  }
  CHECK(gpu::default_context().validation_errors() == 0);
}

TEST_CASE("SIFT features of a rotated image match where they should", "[match][gpu]") {
  const int w = 160, h = 120;
  const ImageF im = test::render_blobs(test::random_blobs(w, h, 90, 21), w, h, 1.0);
  SiftExtractor ex(gpu::default_context());
  const FeatureSet a = ex.extract(im), b = ex.extract(test::rotate90(im));
  Matcher m(gpu::default_context());
  const auto matches = m.match(a, b);
  REQUIRE(matches.size() > 30);
  size_t good = 0;
  for (const Match& x : matches) {
    const Keypoint &p = a.keypoints[x.i1], &q = b.keypoints[x.i2];
    if (std::hypot(q.x - (h - p.y), q.y - p.x) < 1.5) ++good;
  }
  CHECK(good >= 0.95 * matches.size());
}
