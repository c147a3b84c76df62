#pragma once
// The Vulkan context: instance, one device and its compute queue, the queried
// features every module plans with, and the kernel/pipeline caches.
//
// Device choice: $PX_DEVICE or set_default_device() ("lavapipe", a name
// substring, or an index from list_devices()); otherwise discrete GPU, then
// integrated, then virtual, then CPU. Validation layers are enabled in debug
// builds or with PX_VALIDATION=1, when installed.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "gpu/kernel.h"
#include "gpu/vk.h"

namespace px::gpu {

struct Features {
  std::string name, driver, type;  // type: discrete|integrated|virtual|cpu|other
  uint32_t vendor_id = 0, device_id = 0, api_version = 0;
  bool is_lavapipe = false;
  // Subgroups: never assume a size; kernels read these at pipeline creation.
  uint32_t subgroup_size = 0, min_subgroup_size = 0, max_subgroup_size = 0;
  VkSubgroupFeatureFlags subgroup_ops = 0;
  bool subgroup_size_control = false;  // requiredSubgroupSize + full subgroups
  // Atomics: the CAS fallback path exists for devices without float atomics.
  bool float_atomic_add = false, shared_float_atomic_add = false, int64_atomics = false;
  bool int64 = false, float16 = false, int16 = false, storage16 = false;
  // Limits.
  uint64_t max_storage_buffer_range = 0, max_allocation = 0, device_local_bytes = 0;
  uint32_t max_workgroup_count[3] = {}, max_workgroup_size[3] = {}, max_invocations = 0;
  uint32_t max_shared_memory = 0, max_push_constants = 0;
  bool timestamps = false;
  double timestamp_period_ns = 0;
  bool host_visible_device_memory = false;  // UMA/CPU: skip staging copies
};

struct DeviceInfo {
  uint32_t index;
  Features features;
};

// All physical devices the loader reports (no device is created).
std::vector<DeviceInfo> list_devices();

// Overrides $PX_DEVICE for default_context(); call before first use.
void set_default_device(const std::string& selector);
// A window system's instance extensions (GLFW's) for default_context(); call
// before first use. The device then takes a graphics + compute queue and
// enables VK_KHR_swapchain where it has them (Context::swapchain()).
void set_presentation_extensions(const std::vector<std::string>& instance_extensions);

class Context {
 public:
  explicit Context(const std::string& selector = "");
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;

  const Features& features() const { return features_; }
  uint32_t device_index() const { return device_index_; }
  bool validation() const { return validation_; }
  // VK_KHR_swapchain enabled (presentation was asked for and the device has it).
  bool swapchain() const { return swapchain_; }
  // Validation-layer errors seen so far (tests assert none).
  uint32_t validation_errors() const;

  // The kernel of a declaration with these specialization constants (and a
  // required subgroup size, if any), created once and cached.
  template <class P>
  TypedKernel<P> kernel(const shaderio::KernelDecl<P>& decl, Spec spec = {}, uint32_t subgroup_size = 0) {
    return {&kernel(describe(decl, std::move(spec), subgroup_size))};
  }
  // The untyped form, for code that checks declarations themselves.
  const Kernel& kernel(const KernelDesc& desc);
  void save_pipeline_cache();

  VkInstance instance() const { return instance_; }
  VkPhysicalDevice physical() const { return phys_; }
  VkDevice device() const { return device_; }
  VkQueue queue() const { return queue_; }
  uint32_t queue_family() const { return queue_family_; }
  VkCommandPool command_pool() const { return pool_; }
  VkPipelineCache pipeline_cache() const { return pipeline_cache_; }
  // Memory type with all `required` flags, preferring `preferred` too.
  uint32_t memory_type(uint32_t type_bits, VkMemoryPropertyFlags required,
                       VkMemoryPropertyFlags preferred = 0) const;

  PFN_vkCmdPushDescriptorSetKHR cmd_push_descriptor_set = nullptr;

 private:
  void load_pipeline_cache();
  VkInstance instance_ = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger_ = VK_NULL_HANDLE;
  VkPhysicalDevice phys_ = VK_NULL_HANDLE;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueue queue_ = VK_NULL_HANDLE;
  uint32_t queue_family_ = 0, device_index_ = 0;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkPipelineCache pipeline_cache_ = VK_NULL_HANDLE;
  std::string pipeline_cache_path_;
  VkPhysicalDeviceMemoryProperties mem_props_{};
  Features features_;
  bool validation_ = false, swapchain_ = false;
  std::mutex kernels_mu_;
  std::map<std::string, std::unique_ptr<Kernel>> kernels_;
};

// Process-wide context on the selected device, created on first use.
Context& default_context();
// Validation errors the default context has seen, or -1 where it was never
// created (the tests' main checks this after the session).
int64_t default_context_validation_errors();

}  // namespace px::gpu
