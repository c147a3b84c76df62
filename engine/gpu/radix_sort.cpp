#include "gpu/radix_sort.h"

#include <algorithm>

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/gpu_interface.h"
#include "gpu/probe.h"

namespace px::gpu {

RadixSort::RadixSort(Context& ctx) : ctx_(ctx) {
  sg_ = ctx.features().subgroup_size;
  if (sg_ < 4 || sg_ > 128 || (sg_ & (sg_ - 1)))
    throw Error(strf("radix sort: subgroup size %u unsupported (needs a power of two in 4..128)", sg_));
  block_keys_ = sg_ * PX_RADIX_ITEMS_PER_LANE;
}

void RadixSort::sort(Stream& s, Buffer& keys, Buffer* values, uint64_t n, bool key64, uint32_t key_bits,
                     int bindings) {
  if (key_bits == 0 || key_bits > (key64 ? 64u : 32u))
    throw Error(strf("radix sort: key_bits %u must be 1..%u", key_bits, key64 ? 64 : 32));
  if (n > (1ull << 31)) throw Error("radix sort: more than 2^31 keys");
  const uint64_t kw = key64 ? 2 : 1;
  keys.check_range(0, n * 4 * kw);
  if (values) values->check_range(0, n * 4);
  if (n <= 1) return;

  const uint32_t nb = uint32_t((n + block_keys_ - 1) / block_keys_);
  ensure_size(s, tmp_keys_, n * 4 * kw);
  if (values) ensure_size(s, tmp_vals_, n * 4);
  ensure_size(s, hist_, (uint64_t(PX_RADIX_BINS) * nb + PX_RADIX_BINS) * 4);

  const uint64_t key_bytes = n * 4 * kw, hist_bytes = (uint64_t(PX_RADIX_BINS) * nb + PX_RADIX_BINS) * 4;
  const bool bind = use_bindings(ctx_, bindings, std::max(key_bytes, hist_bytes), "radix sort");
  auto b = [&](const Buffer* x, uint64_t bytes) { return clamped_bind(ctx_, x ? *x : keys, bytes); };
  const Spec spec = {{PX_SPEC_WG, sg_},
                     {PX_SPEC_KEY64, key64 ? 1u : 0u},
                     {PX_SPEC_VALUES, values ? 1u : 0u},
                     {PX_SPEC_RADIX_BIND, bind ? 1u : 0u}};
  auto up = ctx_.kernel(shaderio::kRadixUpsweep, spec, sg_);
  auto scan = ctx_.kernel(shaderio::kRadixScan, spec, sg_);
  auto scatter = ctx_.kernel(shaderio::kRadixScatter, spec, sg_);

  const Buffer* kin = &keys;
  const Buffer* kout = &tmp_keys_;
  const Buffer* vin = values;
  const Buffer* vout = values ? &tmp_vals_ : nullptr;
  const uint32_t passes = (key_bits + 7) / 8;
  Groups grid = grid_1d(ctx_, nb);
  for (uint32_t pass = 0; pass < passes; ++pass) {
    const shaderio::RadixPush p{.keys_in = kin->address(),
                                .keys_out = kout->address(),
                                .vals_in = vin ? vin->address() : 0,
                                .vals_out = vout ? vout->address() : 0,
                                .hist = hist_.address(),
                                .n = uint32_t(n),
                                .shift = pass * 8,
                                .num_blocks = nb,
                                .block_keys = block_keys_,
                                .digit_mask = (1u << std::min(8u, key_bits - pass * 8)) - 1};
    const Bind h = b(&hist_, hist_bytes);
    s.dispatch_groups(up, grid, {b(kin, key_bytes), h}, p);
    s.dispatch_groups(scan, {PX_RADIX_BINS, 1, 1}, {h}, p);
    s.dispatch_groups(scatter, grid,
                      {b(kin, key_bytes), b(kout, key_bytes), b(vin, n * 4), b(vout, n * 4), h}, p);
    std::swap(kin, kout);
    std::swap(vin, vout);
  }
  if (passes % 2) {  // result is in the temporaries: copy back (vkCmdCopyBuffer is the fast path)
    s.copy(tmp_keys_, keys, n * 4 * kw);
    if (values) s.copy(tmp_vals_, *values, n * 4);
  }
}

}  // namespace px::gpu
