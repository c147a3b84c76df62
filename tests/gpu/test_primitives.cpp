#include <catch2/catch.hpp>

#include <algorithm>
#include <bit>
#include <cmath>
#include <numeric>
#include <random>

#include "gpu/context.h"
#include "gpu/primitives.h"
#include "gpu/radix_sort.h"

using namespace px;
using namespace px::gpu;

namespace {
const std::vector<uint64_t> kSizes = {0, 1, 7, 1023, 2048, 2049, 65537, (1u << 22) + 3};

std::vector<uint32_t> random_words(uint64_t n, uint32_t seed, uint32_t mask = 0xffffffffu) {
  std::mt19937 rng(seed);
  std::vector<uint32_t> v(n);
  for (auto& x : v) x = rng() & mask;
  return v;
}
}  // namespace

TEST_CASE("reduce matches a CPU reference for uint, int and float", "[gpu][primitives]") {
  Context& ctx = default_context();
  Primitives prim(ctx);
  for (uint64_t n : kSizes) {
    INFO("n = " << n);
    auto u = random_words(n, uint32_t(n), 0xffff);
    std::vector<float> f(n);
    std::mt19937 rng(3);
    std::uniform_real_distribution<float> dist(-1.f, 1.f);
    for (auto& x : f) x = dist(rng);
    Buffer bu(ctx, n * 4), bf(ctx, n * 4), out(ctx, 9 * 4);
    bu.upload(u);
    bf.upload(f);
    Stream s(ctx);
    int slot = 0;
    for (ReduceOp op : {ReduceOp::sum, ReduceOp::min, ReduceOp::max}) {
      prim.reduce(s, bu, n, Scalar::u32, op, out, slot++);
      prim.reduce(s, bu, n, Scalar::i32, op, out, slot++);
      prim.reduce(s, bf, n, Scalar::f32, op, out, slot++);
    }
    s.submit_and_wait();
    auto r = out.download<uint32_t>(9);
    uint32_t usum = std::accumulate(u.begin(), u.end(), 0u);
    REQUIRE(r[0] == usum);
    REQUIRE(r[1] == usum);  // small non-negative values: int sum == uint sum
    double fsum = std::accumulate(f.begin(), f.end(), 0.0);
    REQUIRE(std::abs(std::bit_cast<float>(r[2]) - fsum) <= 1e-6 * n + 1e-6);
    if (n) {
      REQUIRE(r[3] == *std::min_element(u.begin(), u.end()));
      REQUIRE(std::bit_cast<float>(r[5]) == *std::min_element(f.begin(), f.end()));
      REQUIRE(r[6] == *std::max_element(u.begin(), u.end()));
      REQUIRE(std::bit_cast<float>(r[8]) == *std::max_element(f.begin(), f.end()));
    } else {
      REQUIRE(r[3] == 0xffffffffu);
      REQUIRE(std::isinf(std::bit_cast<float>(r[5])));
    }
  }
}

TEST_CASE("float reduce is bit-identical across reruns", "[gpu][primitives]") {
  Context& ctx = default_context();
  Primitives prim(ctx);
  const uint64_t n = 1000003;
  std::vector<float> f(n);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> dist(-1e3f, 1e3f);
  for (auto& x : f) x = dist(rng);
  Buffer b(ctx, n * 4), out(ctx, 4 * 4);
  b.upload(f);
  Stream s(ctx);
  for (int i = 0; i < 4; ++i) prim.reduce(s, b, n, Scalar::f32, ReduceOp::sum, out, i);
  s.submit_and_wait();
  auto r = out.download<uint32_t>(4);
  REQUIRE(r[0] == r[1]);
  REQUIRE(r[0] == r[2]);
  REQUIRE(r[0] == r[3]);
}

TEST_CASE("scan matches a CPU reference, exclusive and inclusive", "[gpu][primitives]") {
  Context& ctx = default_context();
  Primitives prim(ctx);
  for (uint64_t n : kSizes) {
    INFO("n = " << n);
    auto u = random_words(n, 5 + uint32_t(n));
    std::vector<float> f(n);
    std::mt19937 rng(9);
    std::uniform_real_distribution<float> dist(0.f, 1.f);
    for (auto& x : f) x = dist(rng);
    Buffer bu(ctx, n * 4), ex(ctx, n * 4), in(ctx, n * 4), bf(ctx, n * 4), fex(ctx, n * 4);
    bu.upload(u);
    bf.upload(f);
    Stream s(ctx);
    prim.scan(s, bu, ex, n, Scalar::u32, false);
    prim.scan(s, bu, in, n, Scalar::u32, true);
    prim.scan(s, bf, fex, n, Scalar::f32, false);
    s.submit_and_wait();
    std::vector<uint32_t> want_ex(n), want_in(n);
    uint32_t run = 0;
    for (uint64_t i = 0; i < n; ++i) {
      want_ex[i] = run;
      run += u[i];
      want_in[i] = run;
    }
    REQUIRE(ex.download<uint32_t>(n) == want_ex);
    REQUIRE(in.download<uint32_t>(n) == want_in);
    auto got = fex.download<float>(n);
    double frun = 0, worst = 0;
    for (uint64_t i = 0; i < n; ++i) {
      worst = std::max(worst, std::abs(got[i] - frun) / std::max(1.0, frun));
      frun += f[i];
    }
    REQUIRE(worst < 1e-4);
  }
}

TEST_CASE("scan works in place", "[gpu][primitives]") {
  Context& ctx = default_context();
  Primitives prim(ctx);
  const uint64_t n = 100001;
  std::vector<uint32_t> ones(n, 1);
  Buffer b(ctx, n * 4);
  b.upload(ones);
  Stream s(ctx);
  prim.scan(s, b, b, n, Scalar::u32, false);
  s.submit_and_wait();
  auto got = b.download<uint32_t>(n);
  for (uint64_t i = 0; i < n; i += 997) REQUIRE(got[i] == i);
  REQUIRE(got[n - 1] == n - 1);
}

namespace {
template <class K>
void check_sort(Context& ctx, RadixSort& sorter, const std::vector<K>& keys, uint32_t bits, bool values) {
  const uint64_t n = keys.size();
  const bool key64 = sizeof(K) == 8;
  std::vector<uint32_t> idx(n);
  std::iota(idx.begin(), idx.end(), 0u);
  // Reference: std::stable_sort on the masked key, carrying the index.
  const K mask = bits >= 8 * sizeof(K) ? K(~K(0)) : K((K(1) << bits) - 1);
  std::vector<uint32_t> ref(idx);
  std::stable_sort(ref.begin(), ref.end(),
                   [&](uint32_t a, uint32_t b) { return (keys[a] & mask) < (keys[b] & mask); });
  for (int bindings : {0, 1}) {  // the kernels' address and binding variants
    INFO("bindings " << bindings);
    Buffer kb(ctx, n * sizeof(K)), vb(ctx, n * 4);
    kb.upload(keys);
    vb.upload(idx);
    Stream s(ctx);
    sorter.sort(s, kb, values ? &vb : nullptr, n, key64, bits, bindings);
    s.submit_and_wait();
    auto got = kb.download<K>(n);
    for (uint64_t i = 0; i < n; ++i)
      if (got[i] != keys[ref[i]]) FAIL("key mismatch at " << i << " of " << n);
    if (values) REQUIRE(vb.download<uint32_t>(n) == ref);
  }
}
}  // namespace

TEST_CASE("radix sort of 32-bit keys matches std::stable_sort exactly", "[gpu][sort]") {
  Context& ctx = default_context();
  RadixSort sorter(ctx);
  for (uint64_t n : kSizes) {
    INFO("n = " << n);
    check_sort(ctx, sorter, random_words(n, uint32_t(n) + 1), 32, true);
  }
}

TEST_CASE("radix sort is stable on duplicate keys and partial key bits", "[gpu][sort]") {
  Context& ctx = default_context();
  RadixSort sorter(ctx);
  for (uint64_t n : {7ull, 1023ull, 65537ull}) {
    INFO("n = " << n);
    check_sort(ctx, sorter, random_words(n, 77, 0x7), 32, true);       // 8 distinct keys
    check_sort(ctx, sorter, random_words(n, 78), 12, true);            // sort on 12 bits only
    check_sort(ctx, sorter, std::vector<uint32_t>(n, 42u), 32, true);  // all equal
    check_sort(ctx, sorter, random_words(n, 79), 32, false);           // keys only
  }
}

TEST_CASE("radix sort of 64-bit keys with payload matches std::stable_sort", "[gpu][sort]") {
  Context& ctx = default_context();
  RadixSort sorter(ctx);
  for (uint64_t n : kSizes) {
    INFO("n = " << n);
    std::mt19937_64 rng(n + 5);
    std::vector<uint64_t> keys(n);
    // Splat-style keys: a few tiles in the high word, depth bits in the low word.
    for (auto& k : keys) k = (uint64_t(rng() % 300) << 32) | (rng() & 0xffffffffu);
    check_sort(ctx, sorter, keys, 64, true);
    check_sort(ctx, sorter, keys, 41, true);  // tile bits needed: 9 above the 32 depth bits
  }
}

TEST_CASE("radix sort rejects bad arguments", "[gpu][sort]") {
  Context& ctx = default_context();
  RadixSort sorter(ctx);
  Buffer kb(ctx, 64);
  Stream s(ctx);
  REQUIRE_THROWS_AS(sorter.sort(s, kb, nullptr, 16, false, 0), Error);
  REQUIRE_THROWS_AS(sorter.sort(s, kb, nullptr, 16, false, 33), Error);
  REQUIRE_THROWS_AS(sorter.sort(s, kb, nullptr, 17, false, 32), Error);  // buffer too small
}
