#pragma once
// Vulkan include + the one error type for failed Vulkan calls.
#include <vulkan/vulkan.h>

#include <stdexcept>
#include <string>

namespace px {

// A failed Vulkan call: which call, and the VkResult it returned.
class GpuError : public std::runtime_error {
 public:
  GpuError(const std::string& call, VkResult r);
  VkResult result() const { return result_; }

 private:
  VkResult result_;
};

const char* vk_result_name(VkResult r);

namespace gpu {

// A zeroed Vulkan structure with its sType set (pNext null): what
// `VkX x{VK_STRUCTURE_TYPE_X}` meant, without a missing-initializer warning.
template <class T>
T vk_struct(VkStructureType type) {
  T s{};
  s.sType = type;
  return s;
}
// A device-owned Vulkan handle, destroyed with `Destroy` when it goes out of
// scope: every handle is owned from the moment it is created, so a throw
// between two creations leaks nothing. Move-only.
template <class H, void (*Destroy)(VkDevice, H, const VkAllocationCallbacks*)>
class Owned {
 public:
  Owned() = default;
  explicit Owned(VkDevice d) : device_(d) {}
  ~Owned() { reset(); }
  Owned(Owned&& o) noexcept : device_(o.device_), h_(o.h_) { o.h_ = VK_NULL_HANDLE; }
  Owned& operator=(Owned&& o) noexcept {
    if (this != &o) {
      reset();
      device_ = o.device_;
      h_ = o.h_;
      o.h_ = VK_NULL_HANDLE;
    }
    return *this;
  }
  Owned(const Owned&) = delete;
  Owned& operator=(const Owned&) = delete;
  H get() const { return h_; }
  H* out() {
    reset();
    return &h_;
  }  // for vkCreate*(..., out())
  void reset() {
    if (h_ != VK_NULL_HANDLE) Destroy(device_, h_, nullptr);
    h_ = VK_NULL_HANDLE;
  }

 private:
  VkDevice device_ = VK_NULL_HANDLE;
  H h_ = VK_NULL_HANDLE;
};
}  // namespace gpu

}  // namespace px

#define PX_VK(call)                                                    \
  do {                                                                 \
    VkResult px_vk_r_ = (call);                                        \
    if (px_vk_r_ != VK_SUCCESS) throw ::px::GpuError(#call, px_vk_r_); \
  } while (0)
