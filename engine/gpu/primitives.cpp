#include "gpu/primitives.h"

#include <bit>
#include <limits>

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/gpu_interface.h"

namespace px::gpu {
namespace {

uint64_t blocks_of(uint64_t n) { return (n + PX_REDUCE_BLOCK - 1) / PX_REDUCE_BLOCK; }

uint32_t identity_bits(Scalar t, ReduceOp op) {
  if (op == ReduceOp::sum) return 0;
  bool mn = op == ReduceOp::min;
  switch (t) {
    case Scalar::u32:
      return mn ? 0xffffffffu : 0u;
    case Scalar::i32:
      return mn ? 0x7fffffffu : 0x80000000u;
    case Scalar::f32:
      return std::bit_cast<uint32_t>(mn ? std::numeric_limits<float>::infinity()
                                        : -std::numeric_limits<float>::infinity());
  }
  return 0;
}

void check_n(uint64_t n, const char* what) {
  if (n > 0xffffffffull - PX_REDUCE_BLOCK)
    throw Error(strf("%s: n = %llu exceeds 2^32 elements", what, (unsigned long long)n));
}

}  // namespace

Buffer& Primitives::scratch(Stream& s, size_t level, uint64_t words) {
  if (scratch_.size() <= level) scratch_.resize(level + 1);
  ensure_size(s, scratch_[level], words * 4);
  return scratch_[level];
}

void Primitives::reduce(Stream& s, const Buffer& src, uint64_t n, Scalar type, ReduceOp op, const Buffer& dst,
                        uint64_t dst_index) {
  check_n(n, "reduce");
  src.check_range(0, n * 4);
  dst.check_range(dst_index * 4, 4);
  if (n == 0) {
    s.fill(dst, identity_bits(type, op), dst_index * 4, 4);
    return;
  }
  auto k =
      ctx_.kernel(shaderio::kReduce, {{PX_SPEC_REDUCE_OP, uint32_t(op)}, {PX_SPEC_SCALAR, uint32_t(type)}});
  uint64_t in = src.address();
  for (size_t level = 0;; ++level) {
    uint64_t nb = blocks_of(n);
    uint64_t out = nb == 1 ? dst.address(dst_index * 4) : scratch(s, level, nb).address();
    s.dispatch_groups(k, grid_1d(ctx_, nb), {},
                      shaderio::ReducePush{.src = in, .dst = out, .n = uint32_t(n)});
    if (nb == 1) return;
    in = out;
    n = nb;
  }
}

void Primitives::scan(Stream& s, const Buffer& src, const Buffer& dst, uint64_t n, Scalar type,
                      bool inclusive) {
  check_n(n, "scan");
  if (type == Scalar::i32) type = Scalar::u32;  // two's complement: same bits
  src.check_range(0, n * 4);
  dst.check_range(0, n * 4);
  if (n) scan_level(s, src.address(), dst.address(), n, type, inclusive, 0);
}

void Primitives::scan_level(Stream& s, uint64_t src, uint64_t dst, uint64_t n, Scalar type, bool inclusive,
                            size_t level) {
  auto k = ctx_.kernel(shaderio::kScan,
                       {{PX_SPEC_SCALAR, uint32_t(type)}, {PX_SPEC_INCLUSIVE, inclusive ? 1u : 0u}});
  uint64_t nb = blocks_of(n);
  uint64_t offsets = 0;
  if (nb > 1) {
    // Block sums, scanned exclusively (recursively) into block offsets.
    uint64_t sums = scratch(s, level, nb).address();
    auto r = ctx_.kernel(shaderio::kReduce, {{PX_SPEC_REDUCE_OP, 0}, {PX_SPEC_SCALAR, uint32_t(type)}});
    s.dispatch_groups(r, grid_1d(ctx_, nb), {},
                      shaderio::ReducePush{.src = src, .dst = sums, .n = uint32_t(n)});
    scan_level(s, sums, sums, nb, type, false, level + 1);
    offsets = sums;
  }
  s.dispatch_groups(k, grid_1d(ctx_, nb), {},
                    shaderio::ScanPush{.src = src, .dst = dst, .offsets = offsets, .n = uint32_t(n)});
}

}  // namespace px::gpu
