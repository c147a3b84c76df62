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

}  // namespace px

#define PX_VK(call)                                          \
  do {                                                       \
    VkResult px_vk_r_ = (call);                              \
    if (px_vk_r_ != VK_SUCCESS) throw ::px::GpuError(#call, px_vk_r_); \
  } while (0)
