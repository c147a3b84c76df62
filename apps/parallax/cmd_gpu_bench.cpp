// `parallax bench sort [--json] [--n N]`: our GPU radix sort against
// std::sort and std::stable_sort on the same keys, in the same run.
// `parallax bench memory [--n N]`: what a 32-bit word of shader memory
// traffic costs per access mode (bindings vs buffer addresses, uint vs uvec4).
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cstdio>
#include <random>

#include "commands.h"
#include "core/log.h"
#include "core/timer.h"
#include "gpu/context.h"
#include "gpu/gpu_interface.h"
#include "gpu/probe.h"
#include "gpu/radix_sort.h"
#include "gpu/stream.h"

namespace px::cli {
namespace {

template <class F>
double median_ms(int reps, F&& f) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) t.push_back(f());
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

struct Row {
  std::string what;
  uint64_t n;
  double ours_ms, ours_gpu_ms, sort_ms, stable_ms;
};

Row bench_case(gpu::Context& ctx, uint64_t n, bool key64, bool with_values, int reps) {
  std::mt19937_64 rng(42 + n);
  std::vector<uint64_t> keys(n);
  for (auto& k : keys) k = key64 ? rng() : (rng() & 0xffffffffu);
  std::vector<uint32_t> vals(n);
  for (uint64_t i = 0; i < n; ++i) vals[i] = uint32_t(i);

  std::vector<uint32_t> words;
  if (key64) {
    words.resize(2 * n);
    std::memcpy(words.data(), keys.data(), 8 * n);
  } else {
    words.resize(n);
    for (uint64_t i = 0; i < n; ++i) words[i] = uint32_t(keys[i]);
  }
  gpu::Buffer kb(ctx, words.size() * 4), vb(ctx, n * 4);
  gpu::RadixSort sorter(ctx);
  gpu::Stream s(ctx);
  double gpu_ms = 0;
  auto run_ours = [&] {
    kb.upload(words);
    if (with_values) vb.upload(vals);
    Timer t;
    s.stage("sort");
    sorter.sort(s, kb, with_values ? &vb : nullptr, n, key64, key64 ? 64 : 32);
    s.submit_and_wait();
    double ms = t.ms();
    gpu_ms = s.total_ms();
    return ms;
  };
  run_ours();  // warm-up: pipelines and scratch
  double ours = median_ms(reps, run_ours);
  double ours_gpu = gpu_ms;

  auto run_std = [&](bool stable) {
    return median_ms(reps, [&] {
      if (with_values) {
        std::vector<std::pair<uint64_t, uint32_t>> kv(n);
        for (uint64_t i = 0; i < n; ++i) kv[i] = {keys[i], vals[i]};
        auto less = [](const auto& a, const auto& b) { return a.first < b.first; };
        Timer t;
        stable ? std::stable_sort(kv.begin(), kv.end(), less) : std::sort(kv.begin(), kv.end(), less);
        return t.ms();
      }
      if (key64) {
        std::vector<uint64_t> k = keys;
        Timer t;
        stable ? std::stable_sort(k.begin(), k.end()) : std::sort(k.begin(), k.end());
        return t.ms();
      }
      std::vector<uint32_t> k(words);
      Timer t;
      stable ? std::stable_sort(k.begin(), k.end()) : std::sort(k.begin(), k.end());
      return t.ms();
    });
  };
  std::string what = std::string(key64 ? "u64" : "u32") + " keys" + (with_values ? " + u32 values" : "");
  return {what, n, ours, ours_gpu, run_std(false), run_std(true)};
}

}  // namespace

void add_gpu_bench(Families& fam) {
  {
    auto* mem = fam.bench.add_subcommand("memory",
                                         "Cost of storage-buffer bindings vs buffer addresses (ns/element)");
    auto n = std::make_shared<uint32_t>(1u << 22);
    mem->add_option("--n", *n, "Elements (default 4194304)")->check(CLI::Range(1u << 10, 1u << 23));
    mem->callback([n] {
      gpu::Context& ctx = gpu::default_context();
      std::printf("device: %s, %u elements\n", ctx.features().name.c_str(), *n);
      const char* names[] = {"uvec4 RMW, binding", "uvec4 RMW, address", "uint RMW, binding",
                             "uint RMW, address"};
      const auto ns = gpu::memory_costs(ctx, *n, 5);
      for (int m = 0; m < 4; ++m)
        std::printf("%-22s %8.2f ns/element %8.2f ns/word\n", names[m], ns[m], ns[m] / (m < 2 ? 4 : 1));
      std::printf("kernels with both variants use %s here (PX_BINDINGS=0|1 overrides)\n",
                  gpu::prefer_bindings(ctx) ? "bindings" : "device addresses");
    });
  }
  auto* cmd = fam.bench.add_subcommand("sort", "GPU radix sort vs std::sort / std::stable_sort (Mkeys/s)");
  struct Opts {
    bool json = false;
    std::vector<uint64_t> sizes{1u << 16, 1u << 20, 1u << 22};
    int reps = 5;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_flag("--json", o->json, "Machine-readable output on stdout");
  cmd->add_option("--n", o->sizes, "Key counts (default 65536 1048576 4194304)");
  cmd->add_option("--reps", o->reps, "Repetitions per measurement (median)")->check(CLI::Range(1, 100));
  cmd->callback([o] {
    gpu::Context& ctx = gpu::default_context();
    std::vector<Row> rows;
    for (uint64_t n : o->sizes) {
      if (n == 0 || n > (1ull << 26)) throw Error(strf("--n: %llu must be 1..2^26", (unsigned long long)n));
      for (auto [k64, vals] : {std::pair{false, false}, std::pair{false, true}, std::pair{true, true}}) {
        rows.push_back(bench_case(ctx, n, k64, vals, o->reps));
        log::info("bench sort: %s n=%llu done", rows.back().what.c_str(), (unsigned long long)n);
      }
    }
    auto mk = [](uint64_t n, double ms) { return ms > 0 ? n / ms / 1e3 : 0.0; };
    if (o->json) {
      nlohmann::json j;
      j["device"] = ctx.features().name;
      for (auto& r : rows)
        j["results"].push_back({{"case", r.what},
                                {"n", r.n},
                                {"ours_mkeys_s", mk(r.n, r.ours_ms)},
                                {"ours_gpu_mkeys_s", mk(r.n, r.ours_gpu_ms)},
                                {"std_sort_mkeys_s", mk(r.n, r.sort_ms)},
                                {"std_stable_sort_mkeys_s", mk(r.n, r.stable_ms)},
                                {"ratio_vs_std_sort", r.sort_ms / r.ours_ms}});
      std::printf("%s\n", j.dump(2).c_str());
      return;
    }
    std::printf("device: %s\n", ctx.features().name.c_str());
    std::printf("%-22s %10s %12s %12s %12s %14s %9s\n", "case", "n", "ours Mk/s", "(gpu time)", "std::sort",
                "std::stable", "ours/sort");
    for (auto& r : rows)
      std::printf("%-22s %10llu %12.1f %12.1f %12.1f %14.1f %8.2fx\n", r.what.c_str(),
                  (unsigned long long)r.n, mk(r.n, r.ours_ms), mk(r.n, r.ours_gpu_ms), mk(r.n, r.sort_ms),
                  mk(r.n, r.stable_ms), r.sort_ms / r.ours_ms);
  });
}

}  // namespace px::cli
