#pragma once
// GPU primitives, recorded into a Stream (nothing runs until submit_and_wait):
//   fill/copy   Stream::fill / Stream::copy (vkCmdFillBuffer / vkCmdCopyBuffer,
//               the fastest paths on every driver; ~30 GB/s on lavapipe)
//   reduce      sum/min/max of uint, int or float, in a fixed order: float
//               results are bit-identical from run to run
//   scan        exclusive or inclusive prefix sum of uint or float
//   RadixSort   stable LSD sort of 32- or 64-bit keys with an optional 32-bit
//               payload (radix_sort.h)
// Every call takes buffers of 32-bit words by device address, so n may exceed
// what one descriptor binding can cover.
#include <cstdint>

#include "gpu/buffer.h"
#include "gpu/stream.h"

namespace px::gpu {

enum class Scalar : uint32_t { u32 = 0, i32 = 1, f32 = 2 };
enum class ReduceOp : uint32_t { sum = 0, min = 1, max = 2 };

class Primitives {
 public:
  explicit Primitives(Context& ctx) : ctx_(ctx) {}

  // dst[dst_index] = op over src[0..n). n == 0 writes the identity. uint sums wrap.
  void reduce(Stream& s, const Buffer& src, uint64_t n, Scalar type, ReduceOp op, const Buffer& dst,
              uint64_t dst_index = 0);
  // dst[i] = sum of src[0..i) (exclusive) or src[0..i] (inclusive). dst may be src.
  void scan(Stream& s, const Buffer& src, const Buffer& dst, uint64_t n, Scalar type, bool inclusive);

 private:
  void scan_level(Stream& s, uint64_t src, uint64_t dst, uint64_t n, Scalar type, bool inclusive,
                  size_t level);
  Buffer& scratch(Stream& s, size_t level, uint64_t words);
  Context& ctx_;
  std::vector<Buffer> scratch_;  // per recursion level; reused by later calls
};

}  // namespace px::gpu
