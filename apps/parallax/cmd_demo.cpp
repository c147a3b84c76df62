// `parallax demo [--out DIR]`: the main job, one stage per module, on the
// default scene shipped in scenes/. Each stage prints one result line.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <random>

#include "commands.h"
#include "core/log.h"
#include "core/timer.h"
#include "gpu/context.h"
#include "gpu/radix_sort.h"

namespace px::cli {
namespace {

struct Demo {
  std::filesystem::path out;
  gpu::Context* ctx;
};

// Stage 0: the device and a checked GPU sort, so a broken driver shows first.
void stage_gpu(Demo& d) {
  gpu::Context& ctx = *d.ctx;
  const uint64_t n = 1u << 20;
  std::mt19937 rng(7);
  std::vector<uint32_t> keys(n), vals(n);
  for (uint64_t i = 0; i < n; ++i) {
    keys[i] = rng();
    vals[i] = uint32_t(i);
  }
  gpu::Buffer kb(ctx, n * 4), vb(ctx, n * 4);
  kb.upload(keys);
  vb.upload(vals);
  gpu::RadixSort sorter(ctx);
  gpu::Stream s(ctx);
  Timer t;
  sorter.sort(s, kb, &vb, n, false, 32);
  s.submit_and_wait();
  double ms = t.ms();
  auto got = kb.download<uint32_t>(n);
  auto perm = vb.download<uint32_t>(n);
  std::vector<uint32_t> ref = keys;
  std::stable_sort(ref.begin(), ref.end());
  bool ok = got == ref;
  for (uint64_t i = 0; ok && i < n; ++i) ok = keys[perm[i]] == got[i];
  if (!ok) throw std::runtime_error("demo: GPU radix sort disagrees with std::stable_sort");
  std::printf("[gpu]     %s: sorted %llu keys in %.1f ms (%.0f Mkeys/s), matches std::stable_sort\n",
              ctx.features().name.c_str(), (unsigned long long)n, ms, n / ms / 1e3);
}

}  // namespace

void add_demo(Families& fam) {
  auto* cmd = fam.app.add_subcommand("demo", "Run every module's stage on the default scene");
  auto out = std::make_shared<std::string>("demo-out");
  cmd->add_option("--out", *out, "Output folder (default demo-out)");
  cmd->callback([out] {
    Demo d{*out, &gpu::default_context()};
    std::filesystem::create_directories(d.out);
    const std::vector<std::pair<const char*, std::function<void(Demo&)>>> stages = {
        {"gpu", stage_gpu},
        {"active", [](Demo& d) { demo_active(d.out.string()); }},
    };
    Timer total;
    for (auto& [name, fn] : stages) {
      Timer t;
      fn(d);
      log::debug("demo stage %s: %.1f s", name, t.seconds());
    }
    std::printf("demo finished in %.1f s; outputs in %s\n", total.seconds(), d.out.c_str());
  });
}

}  // namespace px::cli
