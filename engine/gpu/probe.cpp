#include "gpu/probe.h"

#include <algorithm>
#include <cstdlib>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/log.h"
#include "gpu/buffer.h"
#include "gpu/context.h"
#include "gpu/gpu_interface.h"
#include "gpu/kernel.h"
#include "gpu/stream.h"

namespace px::gpu {

std::array<double, 4> memory_costs(Context& ctx, uint32_t n, int reps) {
  Buffer b4(ctx, uint64_t(n) * 16), b1(ctx, uint64_t(n) * 4);
  {
    Stream z(ctx);
    z.fill(b4, 0);
    z.fill(b1, 0);
    z.submit_and_wait();
  }
  std::array<double, 4> out{};
  for (uint32_t mode = 0; mode < 4; ++mode) {
    auto k = ctx.kernel(shaderio::kMemProbe, {{PX_SPEC_PROBE_MODE, mode}});
    const shaderio::GpuMemProbePush p{.addr4 = b4.address(), .addr1 = b1.address(), .n = n};
    Stream s(ctx);
    auto once = [&] {
      s.stage("probe");
      s.dispatch_groups(k, grid_1d(ctx, (n + PX_MEM_PROBE_ITEMS - 1) / PX_MEM_PROBE_ITEMS), {b4, b1}, p);
      s.submit_and_wait();
      return s.total_ms();
    };
    once();  // warm-up: pipeline creation, first touch
    std::vector<double> t;
    for (int r = 0; r < std::max(1, reps); ++r) t.push_back(once());
    std::nth_element(t.begin(), t.begin() + t.size() / 2, t.end());
    out[mode] = t[t.size() / 2] * 1e6 / n;
  }
  return out;
}

bool prefer_bindings(Context& ctx) {
  if (const char* e = std::getenv("PX_BINDINGS"); e && (*e == '0' || *e == '1')) return *e == '1';
  if (ctx.features().type != "cpu") return false;
  static std::mutex mu;
  static std::map<std::string, bool> known;  // by device name: one probe per process
  std::lock_guard<std::mutex> lock(mu);
  const std::string& key = ctx.features().name;
  if (auto it = known.find(key); it != known.end()) return it->second;
  const auto c = memory_costs(ctx, 1u << 18, 3);
  const bool b = c[2] < 0.8 * c[3];
  log::debug("gpu: uint word by binding %.2f ns, by address %.2f ns: kernels use %s", c[2], c[3],
             b ? "bindings" : "addresses");
  return known[key] = b;
}

bool use_bindings(Context& ctx, int bindings, uint64_t largest, const char* what) {
  const uint64_t range = ctx.features().max_storage_buffer_range;
  const bool fits = largest <= range;
  if (bindings == 1 && !fits)
    throw Error(strf("%s needs %llu-byte bindings, the device binds at most %llu", what,
                     (unsigned long long)largest, (unsigned long long)range));
  return bindings < 0 ? fits && prefer_bindings(ctx) : bindings == 1;
}

Bind clamped_bind(Context& ctx, const Buffer& b, uint64_t bytes) {
  return Bind(b, 0,
              std::min({std::max<uint64_t>(bytes, 4), b.size(), ctx.features().max_storage_buffer_range}));
}

}  // namespace px::gpu
