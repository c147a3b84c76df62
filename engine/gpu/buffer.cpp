#include "gpu/buffer.h"

#include "core/log.h"
#include "gpu/context.h"
#include "gpu/stream.h"

namespace px::gpu {

Buffer::Buffer(Context& ctx, uint64_t bytes, Memory mem) : ctx_(&ctx), size_(bytes) {
  if (bytes == 0) bytes = 4;  // zero-size buffers are invalid in Vulkan; keep size() == 0
  if (bytes > ctx.features().max_allocation && ctx.features().max_allocation)
    throw Error(strf("buffer of %llu bytes exceeds the device's maximum allocation (%llu)",
                     (unsigned long long)bytes, (unsigned long long)ctx.features().max_allocation));
  auto bi = vk_struct<VkBufferCreateInfo>(VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO);
  bi.size = bytes;
  bi.usage = VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT |
             VK_BUFFER_USAGE_TRANSFER_DST_BIT | VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT;
  bi.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  PX_VK(vkCreateBuffer(ctx.device(), &bi, nullptr, &buffer_));
  VkMemoryRequirements req;
  vkGetBufferMemoryRequirements(ctx.device(), buffer_, &req);
  VkMemoryPropertyFlags need = 0, pref = 0;
  switch (mem) {
    case Memory::device:
      need = VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT;
      if (ctx.features().host_visible_device_memory)
        pref = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
      break;
    case Memory::upload:
      need = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
      break;
    case Memory::readback:
      need = VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT;
      pref = VK_MEMORY_PROPERTY_HOST_CACHED_BIT;
      break;
  }
  uint32_t type = ctx.memory_type(req.memoryTypeBits, need, pref);
  auto fi = vk_struct<VkMemoryAllocateFlagsInfo>(VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO);
  fi.flags = VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT;
  auto ai = vk_struct<VkMemoryAllocateInfo>(VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO);
  ai.pNext = &fi;
  ai.allocationSize = req.size;
  ai.memoryTypeIndex = type;
  VkResult r = vkAllocateMemory(ctx.device(), &ai, nullptr, &memory_);
  if (r != VK_SUCCESS) {
    vkDestroyBuffer(ctx.device(), buffer_, nullptr);
    buffer_ = VK_NULL_HANDLE;
    throw GpuError(strf("vkAllocateMemory(%llu bytes)", (unsigned long long)bytes), r);
  }
  PX_VK(vkBindBufferMemory(ctx.device(), buffer_, memory_, 0));
  VkPhysicalDeviceMemoryProperties mp;
  vkGetPhysicalDeviceMemoryProperties(ctx.physical(), &mp);
  if (mp.memoryTypes[type].propertyFlags & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT)
    PX_VK(vkMapMemory(ctx.device(), memory_, 0, VK_WHOLE_SIZE, 0, &mapped_));
}

Buffer::~Buffer() { release(); }

void Buffer::release() {
  if (!ctx_) return;
  if (buffer_) vkDestroyBuffer(ctx_->device(), buffer_, nullptr);
  if (memory_) vkFreeMemory(ctx_->device(), memory_, nullptr);
  buffer_ = VK_NULL_HANDLE;
  memory_ = VK_NULL_HANDLE;
  mapped_ = nullptr;
  size_ = 0;
}

Buffer::Buffer(Buffer&& o) noexcept { *this = std::move(o); }

Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    release();
    ctx_ = o.ctx_;
    buffer_ = o.buffer_;
    memory_ = o.memory_;
    size_ = o.size_;
    mapped_ = o.mapped_;
    o.buffer_ = VK_NULL_HANDLE;
    o.memory_ = VK_NULL_HANDLE;
    o.mapped_ = nullptr;
    o.size_ = 0;
  }
  return *this;
}

uint64_t Buffer::address(uint64_t off) const {
  auto ai = vk_struct<VkBufferDeviceAddressInfo>(VK_STRUCTURE_TYPE_BUFFER_DEVICE_ADDRESS_INFO);
  ai.buffer = buffer_;
  return vkGetBufferDeviceAddress(ctx_->device(), &ai) + off;
}

void Buffer::check_range(uint64_t offset, uint64_t bytes) const {
  if (offset > size_ || bytes > size_ - offset)
    throw Error(strf("buffer range [%llu, +%llu) outside a %llu-byte buffer", (unsigned long long)offset,
                     (unsigned long long)bytes, (unsigned long long)size_));
}

void Buffer::write(const void* src, uint64_t bytes, uint64_t offset) {
  check_range(offset, bytes);
  if (!bytes) return;
  if (mapped_) {
    std::memcpy(static_cast<uint8_t*>(mapped_) + offset, src, bytes);
    return;
  }
  Buffer staging(*ctx_, bytes, Memory::upload);
  std::memcpy(staging.mapped(), src, bytes);
  Stream s(*ctx_);
  s.copy(staging, *this, bytes, 0, offset);
  s.submit_and_wait();
}

void Buffer::read(void* dst, uint64_t bytes, uint64_t offset) const {
  check_range(offset, bytes);
  if (!bytes) return;
  if (mapped_) {
    std::memcpy(dst, static_cast<const uint8_t*>(mapped_) + offset, bytes);
    return;
  }
  Buffer staging(*ctx_, bytes, Memory::readback);
  Stream s(*ctx_);
  s.copy(*this, staging, bytes, offset, 0);
  s.submit_and_wait();
  std::memcpy(dst, staging.mapped(), bytes);
}

}  // namespace px::gpu
