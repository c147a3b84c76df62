// engine/gpu primitives: reduce, scan, radix sort. Shared by GLSL and C++.
// All buffers are passed as device addresses (PX_ADDR) so arrays may exceed
// maxStorageBufferRange (128 MiB on lavapipe); 2^26 64-bit keys are 512 MiB.
#ifndef PX_GPU_INTERFACE_H
#define PX_GPU_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

// Reduce and scan: one workgroup handles a block of WG * ITEMS elements.
#define PX_REDUCE_WG 256
#define PX_REDUCE_ITEMS 8
#define PX_REDUCE_BLOCK (PX_REDUCE_WG * PX_REDUCE_ITEMS)
#define PX_SCAN_WG 256
#define PX_SCAN_ITEMS 8
#define PX_SCAN_BLOCK (PX_SCAN_WG * PX_SCAN_ITEMS)  // must equal PX_REDUCE_BLOCK

// Radix sort: 8-bit digits; a workgroup is one subgroup (any size 4..128) and
// handles ITEMS_PER_LANE * subgroup size keys.
#define PX_RADIX_BINS 256
#define PX_RADIX_ITEMS_PER_LANE 256

// Specialization constant ids.
#define PX_SPEC_REDUCE_OP 0   // 0 sum, 1 min, 2 max
#define PX_SPEC_SCALAR 1      // 0 uint, 1 int, 2 float
#define PX_SPEC_INCLUSIVE 2   // scan: 0 exclusive, 1 inclusive
#define PX_SPEC_WG 3          // radix: local_size_x = subgroup size
#define PX_SPEC_KEY64 4       // radix: keys are 64-bit (two words, low first)
#define PX_SPEC_VALUES 5      // radix: carry a 32-bit payload
#define PX_SPEC_RADIX_BIND 6  // radix: 1 = keys, values and histogram through bindings 0-4 (gpu/probe.h)
#define PX_SPEC_PROBE_MODE 0  // mem_probe: 0-3, the access pattern (gpu/probe.h)
#define PX_MEM_PROBE_WG 64
#define PX_MEM_PROBE_ITEMS 1024  // elements per workgroup

struct ReducePush {
  PX_ADDR src;  // [n] uint/int/float as 32-bit words
  PX_ADDR dst;  // [ceil(n / PX_REDUCE_BLOCK)] one result per workgroup
  PX_UINT n;
  PX_UINT pad PX_ZERO;
};

struct ScanPush {
  PX_ADDR src;      // [n]
  PX_ADDR dst;      // [n], may alias src
  PX_ADDR offsets;  // [blocks] exclusive block offsets, or 0 for none
  PX_UINT n;
  PX_UINT pad PX_ZERO;
};

struct RadixPush {
  PX_ADDR keys_in;   // [n] or [2n] words for 64-bit keys
  PX_ADDR keys_out;
  PX_ADDR vals_in;   // [n], unused without PX_SPEC_VALUES
  PX_ADDR vals_out;
  PX_ADDR hist;      // [BINS * num_blocks] column-major counts, then [BINS] totals
  PX_UINT n;
  PX_UINT shift;       // bit offset of this pass's digit
  PX_UINT num_blocks;
  PX_UINT block_keys;  // keys per workgroup
  PX_UINT digit_mask;  // 0xff, or fewer bits on a last pass past key_bits
  PX_UINT pad PX_ZERO;
};

// gpu/mem_probe: n elements; the addresses of the same buffers as bindings 0, 1.
struct GpuMemProbePush {
  PX_ADDR addr4;  // [n] uvec4
  PX_ADDR addr1;  // [n] uint
  PX_UINT n;
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(GpuMemProbePush) == 24);
static_assert(sizeof(ReducePush) == 24 && offsetof(ReducePush, n) == 16);
static_assert(sizeof(ScanPush) == 32 && offsetof(ScanPush, n) == 24);
static_assert(sizeof(RadixPush) == 64 && offsetof(RadixPush, n) == 40);
static_assert(PX_SCAN_BLOCK == PX_REDUCE_BLOCK);

// Reduce and scan: one workgroup per block of PX_REDUCE_BLOCK elements.
inline constexpr KernelDecl<ReducePush> kReduce{"gpu/reduce", 0, {PX_REDUCE_WG, 1, 1}};
inline constexpr KernelDecl<ScanPush> kScan{"gpu/scan", 0, {PX_SCAN_WG, 1, 1}};
// Radix sort: one subgroup per workgroup (PX_SPEC_WG); bindings used with PX_SPEC_RADIX_BIND.
inline constexpr KernelDecl<RadixPush> kRadixUpsweep{"gpu/radix_upsweep", 2, {0, 1, 1}};
inline constexpr KernelDecl<RadixPush> kRadixScan{"gpu/radix_scan", 1, {0, 1, 1}};
inline constexpr KernelDecl<RadixPush> kRadixScatter{"gpu/radix_scatter", 5, {0, 1, 1}};
inline constexpr KernelDecl<GpuMemProbePush> kMemProbe{"gpu/mem_probe", 2, {PX_MEM_PROBE_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
