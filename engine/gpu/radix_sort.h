#pragma once
// Stable LSD radix sort on the GPU: 8-bit digits, three dispatches per digit
// (histogram, column scan, ballot-ranked scatter). Reduce-then-scan rather
// than decoupled look-back, since Vulkan promises no forward progress between
// workgroups. Works for subgroup sizes 4..128; only the key bits asked for are
// sorted (3DGS sorts tile << 32 | depth with just the tile bits it needs).
#include <cstdint>

#include "gpu/buffer.h"
#include "gpu/stream.h"

namespace px::gpu {

class RadixSort {
 public:
  explicit RadixSort(Context& ctx);

  // Sorts n keys in place, stably, by their low `key_bits` bits. Keys are
  // uint32 (key64 = false) or uint64 (key64 = true, little-endian words).
  // `values` (uint32 per key) is permuted alongside, or nullptr.
  // bindings: 1 or 0 forces the kernels' binding or address variant (the
  // same result); -1 takes prefer_bindings (gpu/probe.h) where the arrays fit.
  void sort(Stream& s, Buffer& keys, Buffer* values, uint64_t n, bool key64, uint32_t key_bits,
            int bindings = -1);

  uint32_t block_keys() const { return block_keys_; }

 private:
  Context& ctx_;
  uint32_t sg_, block_keys_;
  Buffer tmp_keys_, tmp_vals_, hist_;
};

}  // namespace px::gpu
