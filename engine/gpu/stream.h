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

  template <class P>
  void dispatch(const Kernel& k, Groups g, std::initializer_list<Bind> bufs, const P& push) {
    record_dispatch(k, g, bufs, &push, sizeof(P));
  }
  void dispatch(const Kernel& k, Groups g, std::initializer_list<Bind> bufs = {}) {
    record_dispatch(k, g, bufs, nullptr, 0);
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
