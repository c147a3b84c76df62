#pragma once
// Move-only RAII buffers. Every buffer can be a storage buffer, a copy source
// and destination, and has a device address.
//   Memory::device    device-local (host-visible too on lavapipe/UMA, where
//                     upload/download then skip the staging copy)
//   Memory::upload    host-visible, coherent: CPU writes, GPU reads
//   Memory::readback  host-visible, cached: GPU writes, CPU reads
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <vector>

#include "core/error.h"
#include "gpu/vk.h"

namespace px::gpu {

class Context;

enum class Memory { device, upload, readback };

class Buffer {
 public:
  Buffer() = default;
  Buffer(Context& ctx, uint64_t bytes, Memory mem = Memory::device);
  ~Buffer();
  Buffer(Buffer&& o) noexcept;
  Buffer& operator=(Buffer&& o) noexcept;
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;

  VkBuffer handle() const { return buffer_; }
  uint64_t size() const { return size_; }
  bool valid() const { return buffer_ != VK_NULL_HANDLE; }
  bool host_visible() const { return mapped_ != nullptr; }
  uint64_t address(uint64_t byte_offset = 0) const;
  void* mapped() const { return mapped_; }

  // Typed device address of element `first`, with `count` elements checked in range.
  template <class T>
  uint64_t addr(uint64_t first = 0, uint64_t count = 0) const {
    check_range(first * sizeof(T), count * sizeof(T));
    return address(first * sizeof(T));
  }

  void write(const void* src, uint64_t bytes, uint64_t offset = 0);
  void read(void* dst, uint64_t bytes, uint64_t offset = 0) const;
  template <class T>
  void upload(std::span<const T> v, uint64_t first = 0) {
    write(v.data(), v.size_bytes(), first * sizeof(T));
  }
  template <class T>
  void upload(const std::vector<T>& v, uint64_t first = 0) {
    upload(std::span<const T>(v), first);
  }
  template <class T>
  std::vector<T> download(uint64_t count, uint64_t first = 0) const {
    std::vector<T> out(count);
    read(out.data(), count * sizeof(T), first * sizeof(T));
    return out;
  }

  void check_range(uint64_t offset, uint64_t bytes) const;

 private:
  void release();
  Context* ctx_ = nullptr;
  VkBuffer buffer_ = VK_NULL_HANDLE;
  VkDeviceMemory memory_ = VK_NULL_HANDLE;
  uint64_t size_ = 0;
  void* mapped_ = nullptr;
};

}  // namespace px::gpu
