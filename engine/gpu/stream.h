#pragma once
// A command stream records many dispatches, copies and fills into one command
// buffer and submits them together: on lavapipe a submit costs 25-50 us and a
// dispatch 30 us, so work is batched, never submitted per item.
//
// Ordering: every command waits for all earlier ones (a full compute/transfer
// barrier is inserted between consecutive commands), so recorded order is
// execution order. Buffers must outlive submit_and_wait().
//
// Timing: stage("name") starts a named stage, ending the previous one; after
// submit_and_wait(), timings() gives GPU milliseconds per stage.
#include <cstdint>
#include <initializer_list>
#include <string>
#include <utility>
#include <vector>

#include "gpu/buffer.h"
#include "gpu/kernel.h"

namespace px::gpu {

struct Groups {
  uint32_t x = 1, y = 1, z = 1;
};

// Items of a 2D dispatch (pixels, say): groups = ceil(items / workgroup size) per dimension.
struct Extent {
  uint32_t x = 1, y = 1;
};

// Splits `groups` workgroups over x and y so no dimension exceeds the device
// limit; kernels recover the linear index with px_group_index() (common/px.glsl).
Groups grid_1d(const Context& ctx, uint64_t groups);

struct Bind {
  Bind(const Buffer& b, uint64_t off = 0, uint64_t len = VK_WHOLE_SIZE) : buf(&b), offset(off), range(len) {}
  const Buffer* buf;
  uint64_t offset, range;
};

class Stream {
 public:
  explicit Stream(Context& ctx);
  ~Stream();
  Stream(const Stream&) = delete;
  Stream& operator=(const Stream&) = delete;

  // One invocation per item: `items` invocations in 1D (split over x and y
  // beyond the group-count limit; px_group_index() in common/px.glsl), or an
  // Extent in 2D. Items past the end are the kernel's to skip.
  template <class P>
  void dispatch(TypedKernel<P> k, uint64_t items, std::initializer_list<Bind> bufs, const P& push) {
    record_dispatch(*k, groups_for(*k, items), bufs, &push, sizeof(P));
  }
  template <class P>
  void dispatch(TypedKernel<P> k, Extent items, std::initializer_list<Bind> bufs, const P& push) {
    record_dispatch(*k, groups_for(*k, items), bufs, &push, sizeof(P));
  }
  // Explicit workgroup counts, for kernels whose workgroup covers a block
  // (reduce, scan, radix sort, one tile per group).
  template <class P>
  void dispatch_groups(TypedKernel<P> k, Groups g, std::initializer_list<Bind> bufs, const P& push) {
    record_dispatch(*k, g, bufs, &push, sizeof(P));
  }
  void dispatch(TypedKernel<shaderio::NoPush> k, uint64_t items, std::initializer_list<Bind> bufs) {
    record_dispatch(*k, groups_for(*k, items), bufs, nullptr, 0);
  }
  void dispatch_groups(TypedKernel<shaderio::NoPush> k, Groups g, std::initializer_list<Bind> bufs) {
    record_dispatch(*k, g, bufs, nullptr, 0);
  }
  void copy(const Buffer& src, const Buffer& dst, uint64_t bytes, uint64_t src_off = 0, uint64_t dst_off = 0);
  void fill(const Buffer& dst, uint32_t value, uint64_t offset = 0, uint64_t bytes = VK_WHOLE_SIZE);

  // Keeps a buffer alive until the next submit completes (for scratch that is
  // replaced while commands using it are still recorded).
  void retire(Buffer&& b) { retired_.push_back(std::move(b)); }

  void stage(const std::string& name);
  void submit_and_wait();

  std::vector<std::pair<std::string, double>> timings() const { return timings_; }
  double total_ms() const;
  uint32_t commands() const { return commands_; }
  Context& context() const { return ctx_; }

 private:
  Groups groups_for(const Kernel& k, uint64_t items) const;
  Groups groups_for(const Kernel& k, Extent items) const;
  void begin_if_needed();
  void barrier();
  void record_dispatch(const Kernel& k, Groups g, std::initializer_list<Bind> bufs, const void* push,
                       uint32_t push_size);
  Context& ctx_;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
  VkQueryPool queries_ = VK_NULL_HANDLE;
  uint32_t max_queries_ = 256;
  bool recording_ = false;
  uint32_t commands_ = 0, pending_ = 0;
  std::vector<std::string> stage_names_;
  std::vector<Buffer> retired_;
  std::vector<std::pair<std::string, double>> timings_;
};

// Grows `buf` to at least `bytes` without disturbing commands already recorded
// in `s` (the old buffer is retired to the stream). Contents are not kept.
void ensure_size(Stream& s, Buffer& buf, uint64_t bytes, Memory mem = Memory::device);

}  // namespace px::gpu
