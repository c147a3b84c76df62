#include "gpu/context.h"

#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "core/fs.h"
#include "core/log.h"
#include "gpu/kernel.h"
#include "gpu/registry.h"

namespace px {

// One case per macro call, several to a line.
// clang-format off
const char* vk_result_name(VkResult r) {
  switch (r) {
#define C(x) case x: return #x;
    C(VK_SUCCESS) C(VK_NOT_READY) C(VK_TIMEOUT) C(VK_INCOMPLETE) C(VK_ERROR_OUT_OF_HOST_MEMORY)
    C(VK_ERROR_OUT_OF_DEVICE_MEMORY) C(VK_ERROR_INITIALIZATION_FAILED) C(VK_ERROR_DEVICE_LOST)
    C(VK_ERROR_MEMORY_MAP_FAILED) C(VK_ERROR_LAYER_NOT_PRESENT) C(VK_ERROR_EXTENSION_NOT_PRESENT)
    C(VK_ERROR_FEATURE_NOT_PRESENT) C(VK_ERROR_INCOMPATIBLE_DRIVER) C(VK_ERROR_TOO_MANY_OBJECTS)
    C(VK_ERROR_FORMAT_NOT_SUPPORTED) C(VK_ERROR_FRAGMENTED_POOL) C(VK_ERROR_UNKNOWN)
#undef C
    default: return "VkResult(other)";
  }
}
// clang-format on

GpuError::GpuError(const std::string& call, VkResult r)
    : std::runtime_error("Vulkan call failed: " + call + " returned " + vk_result_name(r)), result_(r) {}

namespace gpu {

std::span<const uint32_t> find_spirv(std::string_view name) {
  auto table = embedded_kernels();
  auto it = std::lower_bound(table.begin(), table.end(), name,
                             [](const EmbeddedKernel& k, std::string_view n) { return k.name < n; });
  if (it == table.end() || it->name != name) throw Error("kernel '" + std::string(name) + "': not embedded");
  return {it->words, it->count};
}

namespace {

std::atomic<uint32_t> g_validation_errors{0};
std::string g_default_selector;
std::vector<std::string> g_present_exts;

VKAPI_ATTR VkBool32 VKAPI_CALL on_validation(VkDebugUtilsMessageSeverityFlagBitsEXT sev,
                                             VkDebugUtilsMessageTypeFlagsEXT,
                                             const VkDebugUtilsMessengerCallbackDataEXT* data, void*) {
  if (sev & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) {
    ++g_validation_errors;
    log::error("vulkan validation: %s", data->pMessage);
  } else if (sev & VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT) {
    log::warn("vulkan validation: %s", data->pMessage);
  }
  return VK_FALSE;
}

bool env_on(const char* name) {
  const char* v = std::getenv(name);
  return v && *v && std::strcmp(v, "0") != 0;
}

bool has_layer(const char* name) {
  uint32_t n = 0;
  vkEnumerateInstanceLayerProperties(&n, nullptr);
  std::vector<VkLayerProperties> layers(n);
  vkEnumerateInstanceLayerProperties(&n, layers.data());
  for (auto& l : layers)
    if (!std::strcmp(l.layerName, name)) return true;
  return false;
}

bool has_device_ext(VkPhysicalDevice pd, const char* name) {
  uint32_t n = 0;
  vkEnumerateDeviceExtensionProperties(pd, nullptr, &n, nullptr);
  std::vector<VkExtensionProperties> ext(n);
  vkEnumerateDeviceExtensionProperties(pd, nullptr, &n, ext.data());
  for (auto& e : ext)
    if (!std::strcmp(e.extensionName, name)) return true;
  return false;
}

VkInstance create_instance(bool validation, VkDebugUtilsMessengerEXT* messenger,
                           const std::vector<std::string>& extra_exts = {}) {
  auto app = vk_struct<VkApplicationInfo>(VK_STRUCTURE_TYPE_APPLICATION_INFO);
  app.pApplicationName = "parallax";
  app.pEngineName = "parallax";
  app.apiVersion = VK_API_VERSION_1_3;  // highest we use; 1.2 devices still work
  std::vector<const char*> layers, exts;
  if (validation) {
    layers.push_back("VK_LAYER_KHRONOS_validation");
    exts.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }
  for (const auto& e : extra_exts) exts.push_back(e.c_str());
  auto ci = vk_struct<VkInstanceCreateInfo>(VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO);
  ci.pApplicationInfo = &app;
  ci.enabledLayerCount = uint32_t(layers.size());
  ci.ppEnabledLayerNames = layers.data();
  ci.enabledExtensionCount = uint32_t(exts.size());
  ci.ppEnabledExtensionNames = exts.data();
  VkInstance inst = VK_NULL_HANDLE;
  VkResult r = vkCreateInstance(&ci, nullptr, &inst);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER)
    throw GpuError("vkCreateInstance (no Vulkan 1.2 driver; install mesa-vulkan-drivers for lavapipe)", r);
  PX_VK(r);
  if (validation) {
    auto mi = vk_struct<VkDebugUtilsMessengerCreateInfoEXT>(
        VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT);
    mi.messageSeverity =
        VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT;
    mi.messageType =
        VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT;
    mi.pfnUserCallback = on_validation;
    auto create =
        (PFN_vkCreateDebugUtilsMessengerEXT)vkGetInstanceProcAddr(inst, "vkCreateDebugUtilsMessengerEXT");
    if (create) PX_VK(create(inst, &mi, nullptr, messenger));
  }
  return inst;
}

Features query_features(VkPhysicalDevice pd) {
  Features f;
  auto sg =
      vk_struct<VkPhysicalDeviceSubgroupProperties>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_PROPERTIES);
  auto sgc = vk_struct<VkPhysicalDeviceSubgroupSizeControlProperties>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_SIZE_CONTROL_PROPERTIES);
  auto drv = vk_struct<VkPhysicalDeviceDriverProperties>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES);
  auto p2 = vk_struct<VkPhysicalDeviceProperties2>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2);
  p2.pNext = &sg;
  sg.pNext = &drv;
  VkPhysicalDeviceProperties base;
  vkGetPhysicalDeviceProperties(pd, &base);
  bool v13 = base.apiVersion >= VK_API_VERSION_1_3;
  bool sgc_ext = v13 || has_device_ext(pd, VK_EXT_SUBGROUP_SIZE_CONTROL_EXTENSION_NAME);
  if (sgc_ext) drv.pNext = &sgc;
  vkGetPhysicalDeviceProperties2(pd, &p2);
  const VkPhysicalDeviceLimits& L = p2.properties.limits;
  f.name = p2.properties.deviceName;
  f.driver = std::string(drv.driverName) + " " + drv.driverInfo;
  f.vendor_id = p2.properties.vendorID;
  f.device_id = p2.properties.deviceID;
  f.api_version = p2.properties.apiVersion;
  f.is_lavapipe = drv.driverID == VK_DRIVER_ID_MESA_LLVMPIPE;
  switch (p2.properties.deviceType) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      f.type = "discrete";
      break;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      f.type = "integrated";
      break;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      f.type = "virtual";
      break;
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      f.type = "cpu";
      break;
    default:
      f.type = "other";
  }
  f.subgroup_size = sg.subgroupSize;
  f.subgroup_ops = sg.supportedOperations;
  f.min_subgroup_size = sgc_ext ? sgc.minSubgroupSize : sg.subgroupSize;
  f.max_subgroup_size = sgc_ext ? sgc.maxSubgroupSize : sg.subgroupSize;
  f.max_storage_buffer_range = L.maxStorageBufferRange;
  for (int i = 0; i < 3; ++i) {
    f.max_workgroup_count[i] = L.maxComputeWorkGroupCount[i];
    f.max_workgroup_size[i] = L.maxComputeWorkGroupSize[i];
  }
  f.max_invocations = L.maxComputeWorkGroupInvocations;
  f.max_shared_memory = L.maxComputeSharedMemorySize;
  f.max_push_constants = L.maxPushConstantsSize;
  f.timestamps = L.timestampComputeAndGraphics;
  f.timestamp_period_ns = L.timestampPeriod;

  auto af = vk_struct<VkPhysicalDeviceShaderAtomicFloatFeaturesEXT>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_ATOMIC_FLOAT_FEATURES_EXT);
  auto f13 =
      vk_struct<VkPhysicalDeviceVulkan13Features>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES);
  auto sgf = vk_struct<VkPhysicalDeviceSubgroupSizeControlFeatures>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_SIZE_CONTROL_FEATURES);
  auto f12 =
      vk_struct<VkPhysicalDeviceVulkan12Features>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES);
  auto f11 =
      vk_struct<VkPhysicalDeviceVulkan11Features>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_1_FEATURES);
  auto f2 = vk_struct<VkPhysicalDeviceFeatures2>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2);
  f2.pNext = &f12;
  f12.pNext = &f11;
  void** tail = &f11.pNext;
  if (has_device_ext(pd, VK_EXT_SHADER_ATOMIC_FLOAT_EXTENSION_NAME)) {
    *tail = &af;
    tail = &af.pNext;
  }
  if (v13) {
    *tail = &f13;
    tail = &f13.pNext;
  } else if (sgc_ext) {
    *tail = &sgf;
    tail = &sgf.pNext;
  }
  vkGetPhysicalDeviceFeatures2(pd, &f2);
  f.float_atomic_add = af.shaderBufferFloat32AtomicAdd;
  f.shared_float_atomic_add = af.shaderSharedFloat32AtomicAdd;
  f.int64_atomics = f12.shaderBufferInt64Atomics;
  f.int64 = f2.features.shaderInt64;
  f.float16 = f12.shaderFloat16;
  f.int16 = f2.features.shaderInt16;
  f.storage16 = f11.storageBuffer16BitAccess;
  f.subgroup_size_control = v13 ? (f13.subgroupSizeControl && f13.computeFullSubgroups)
                                : (sgf.subgroupSizeControl && sgf.computeFullSubgroups);
  VkPhysicalDeviceMemoryProperties mp;
  vkGetPhysicalDeviceMemoryProperties(pd, &mp);
  for (uint32_t i = 0; i < mp.memoryHeapCount; ++i)
    if (mp.memoryHeaps[i].flags & VK_MEMORY_HEAP_DEVICE_LOCAL_BIT)
      f.device_local_bytes += mp.memoryHeaps[i].size;
  // Host-visible device-local memory that covers the device-local heap: skip staging.
  for (uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
    auto fl = mp.memoryTypes[i].propertyFlags;
    if ((fl & VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT) && (fl & VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT) &&
        (fl & VK_MEMORY_PROPERTY_HOST_COHERENT_BIT) &&
        mp.memoryHeaps[mp.memoryTypes[i].heapIndex].size >= f.device_local_bytes / 2)
      f.host_visible_device_memory = true;
  }
  auto m3 = vk_struct<VkPhysicalDeviceMaintenance3Properties>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_MAINTENANCE_3_PROPERTIES);
  auto p3 = vk_struct<VkPhysicalDeviceProperties2>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2);
  p3.pNext = &m3;
  vkGetPhysicalDeviceProperties2(pd, &p3);
  f.max_allocation = m3.maxMemoryAllocationSize;
  return f;
}

int type_rank(const std::string& t) {
  return t == "discrete" ? 0 : t == "integrated" ? 1 : t == "virtual" ? 2 : t == "cpu" ? 3 : 4;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// Index of the chosen device in `devs` for `selector` (see context.h).
size_t choose(const std::vector<DeviceInfo>& devs, const std::string& selector) {
  if (devs.empty()) throw Error("no Vulkan device found (install mesa-vulkan-drivers for lavapipe)");
  if (!selector.empty()) {
    bool numeric = std::all_of(selector.begin(), selector.end(), ::isdigit);
    for (size_t i = 0; i < devs.size(); ++i) {
      const Features& f = devs[i].features;
      if (numeric ? std::stoul(selector) == devs[i].index
          : (lower(selector) == "lavapipe" || lower(selector) == "llvmpipe")
              ? f.is_lavapipe
              : lower(f.name).find(lower(selector)) != std::string::npos)
        return i;
    }
    std::string names;
    for (auto& d : devs) names += strf("\n  %u: %s", d.index, d.features.name.c_str());
    throw Error("device '" + selector + "': no such Vulkan device; available:" + names);
  }
  size_t best = 0;
  for (size_t i = 1; i < devs.size(); ++i)
    if (type_rank(devs[i].features.type) < type_rank(devs[best].features.type)) best = i;
  return best;
}

std::vector<DeviceInfo> enumerate(VkInstance inst, std::vector<VkPhysicalDevice>* handles) {
  uint32_t n = 0;
  PX_VK(vkEnumeratePhysicalDevices(inst, &n, nullptr));
  std::vector<VkPhysicalDevice> pds(n);
  PX_VK(vkEnumeratePhysicalDevices(inst, &n, pds.data()));
  std::vector<DeviceInfo> out;
  for (uint32_t i = 0; i < n; ++i) {
    VkPhysicalDeviceProperties p;
    vkGetPhysicalDeviceProperties(pds[i], &p);
    if (p.apiVersion < VK_API_VERSION_1_2) continue;
    out.push_back({i, query_features(pds[i])});
    if (handles) handles->push_back(pds[i]);
  }
  return out;
}

}  // namespace

std::vector<DeviceInfo> list_devices() {
  VkInstance inst = create_instance(false, nullptr);
  std::vector<DeviceInfo> out;
  try {
    out = enumerate(inst, nullptr);
  } catch (...) {
    vkDestroyInstance(inst, nullptr);
    throw;
  }
  vkDestroyInstance(inst, nullptr);
  return out;
}

void set_default_device(const std::string& selector) { g_default_selector = selector; }
void set_presentation_extensions(const std::vector<std::string>& exts) { g_present_exts = exts; }

namespace {
Context* g_default_context = nullptr;
}  // namespace

Context& default_context() {
  static Context ctx(g_default_selector);
  g_default_context = &ctx;
  return ctx;
}

int64_t default_context_validation_errors() {
  return g_default_context ? int64_t(g_default_context->validation_errors()) : -1;
}

Context::Context(const std::string& selector_in) {
  std::string selector = selector_in;
  if (selector.empty() && std::getenv("PX_DEVICE")) selector = std::getenv("PX_DEVICE");
#ifndef NDEBUG
  bool want_validation = !std::getenv("PX_VALIDATION") || env_on("PX_VALIDATION");
#else
  bool want_validation = env_on("PX_VALIDATION");
#endif
  validation_ = want_validation && has_layer("VK_LAYER_KHRONOS_validation");
  const bool present = !g_present_exts.empty();
  instance_ = create_instance(validation_, &messenger_, g_present_exts);

  std::vector<VkPhysicalDevice> handles;
  auto devs = enumerate(instance_, &handles);
  size_t pick = choose(devs, selector);
  phys_ = handles[pick];
  device_index_ = devs[pick].index;
  features_ = devs[pick].features;
  vkGetPhysicalDeviceMemoryProperties(phys_, &mem_props_);

  uint32_t nq = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(phys_, &nq, nullptr);
  std::vector<VkQueueFamilyProperties> qf(nq);
  vkGetPhysicalDeviceQueueFamilyProperties(phys_, &nq, qf.data());
  queue_family_ = ~0u;
  // A window draws its panel with graphics: presenting wants a family with both.
  VkQueueFlags want = VK_QUEUE_COMPUTE_BIT;
  if (present && has_device_ext(phys_, VK_KHR_SWAPCHAIN_EXTENSION_NAME))
    for (auto& q : qf)
      if ((q.queueFlags & VK_QUEUE_GRAPHICS_BIT) && (q.queueFlags & VK_QUEUE_COMPUTE_BIT))
        want |= VK_QUEUE_GRAPHICS_BIT;
  swapchain_ = want & VK_QUEUE_GRAPHICS_BIT;
  for (uint32_t i = 0; i < nq; ++i)
    if ((qf[i].queueFlags & want) == want &&
        (queue_family_ == ~0u || (qf[i].timestampValidBits && !qf[queue_family_].timestampValidBits)))
      queue_family_ = i;
  if (queue_family_ == ~0u) throw Error("device '" + features_.name + "': no compute queue");
  if (!qf[queue_family_].timestampValidBits) features_.timestamps = false;

  if (!has_device_ext(phys_, VK_KHR_PUSH_DESCRIPTOR_EXTENSION_NAME))
    throw Error("device '" + features_.name + "': VK_KHR_push_descriptor is required");
  std::vector<const char*> exts = {VK_KHR_PUSH_DESCRIPTOR_EXTENSION_NAME};
  bool v13 = features_.api_version >= VK_API_VERSION_1_3;
  bool atomic_ext = has_device_ext(phys_, VK_EXT_SHADER_ATOMIC_FLOAT_EXTENSION_NAME);
  if (atomic_ext) exts.push_back(VK_EXT_SHADER_ATOMIC_FLOAT_EXTENSION_NAME);
  if (!v13 && features_.subgroup_size_control) exts.push_back(VK_EXT_SUBGROUP_SIZE_CONTROL_EXTENSION_NAME);
  if (swapchain_) exts.push_back(VK_KHR_SWAPCHAIN_EXTENSION_NAME);

  auto f2 = vk_struct<VkPhysicalDeviceFeatures2>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2);
  f2.features.shaderInt64 = features_.int64;
  f2.features.shaderInt16 = features_.int16;
  auto f11 =
      vk_struct<VkPhysicalDeviceVulkan11Features>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_1_FEATURES);
  f11.storageBuffer16BitAccess = features_.storage16;
  auto f12 =
      vk_struct<VkPhysicalDeviceVulkan12Features>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES);
  f12.bufferDeviceAddress = VK_TRUE;
  f12.shaderFloat16 = features_.float16;
  f12.shaderBufferInt64Atomics = features_.int64_atomics;
  f12.scalarBlockLayout = VK_TRUE;
  f12.hostQueryReset = VK_TRUE;
  auto f13 =
      vk_struct<VkPhysicalDeviceVulkan13Features>(VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES);
  auto sgf = vk_struct<VkPhysicalDeviceSubgroupSizeControlFeatures>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SUBGROUP_SIZE_CONTROL_FEATURES);
  auto af = vk_struct<VkPhysicalDeviceShaderAtomicFloatFeaturesEXT>(
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_ATOMIC_FLOAT_FEATURES_EXT);
  af.shaderBufferFloat32AtomicAdd = features_.float_atomic_add;
  af.shaderBufferFloat32Atomics = features_.float_atomic_add;
  af.shaderSharedFloat32AtomicAdd = features_.shared_float_atomic_add;
  af.shaderSharedFloat32Atomics = features_.shared_float_atomic_add;
  f2.pNext = &f11;
  f11.pNext = &f12;
  void** tail = &f12.pNext;
  if (v13) {
    f13.subgroupSizeControl = features_.subgroup_size_control;
    f13.computeFullSubgroups = features_.subgroup_size_control;
    *tail = &f13;
    tail = &f13.pNext;
  } else if (features_.subgroup_size_control) {
    sgf.subgroupSizeControl = sgf.computeFullSubgroups = VK_TRUE;
    *tail = &sgf;
    tail = &sgf.pNext;
  }
  if (atomic_ext) *tail = &af;

  float prio = 1.f;
  auto qci = vk_struct<VkDeviceQueueCreateInfo>(VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO);
  qci.queueFamilyIndex = queue_family_;
  qci.queueCount = 1;
  qci.pQueuePriorities = &prio;
  auto dci = vk_struct<VkDeviceCreateInfo>(VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO);
  dci.pNext = &f2;
  dci.queueCreateInfoCount = 1;
  dci.pQueueCreateInfos = &qci;
  dci.enabledExtensionCount = uint32_t(exts.size());
  dci.ppEnabledExtensionNames = exts.data();
  PX_VK(vkCreateDevice(phys_, &dci, nullptr, &device_));
  vkGetDeviceQueue(device_, queue_family_, 0, &queue_);
  cmd_push_descriptor_set =
      (PFN_vkCmdPushDescriptorSetKHR)vkGetDeviceProcAddr(device_, "vkCmdPushDescriptorSetKHR");
  auto pci = vk_struct<VkCommandPoolCreateInfo>(VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO);
  pci.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pci.queueFamilyIndex = queue_family_;
  PX_VK(vkCreateCommandPool(device_, &pci, nullptr, &pool_));
  load_pipeline_cache();
  log::debug("gpu: %s (%s), subgroup %u, validation %s", features_.name.c_str(), features_.driver.c_str(),
             features_.subgroup_size, validation_ ? "on" : "off");
}

Context::~Context() {
  if (device_) {
    vkDeviceWaitIdle(device_);
    try {
      save_pipeline_cache();
    } catch (const std::exception& e) {
      log::warn("pipeline cache not saved: %s", e.what());
    }
    kernels_.clear();
    vkDestroyPipelineCache(device_, pipeline_cache_, nullptr);
    vkDestroyCommandPool(device_, pool_, nullptr);
    vkDestroyDevice(device_, nullptr);
  }
  if (messenger_) {
    auto destroy = (PFN_vkDestroyDebugUtilsMessengerEXT)vkGetInstanceProcAddr(
        instance_, "vkDestroyDebugUtilsMessengerEXT");
    if (destroy) destroy(instance_, messenger_, nullptr);
  }
  if (instance_) vkDestroyInstance(instance_, nullptr);
}

uint32_t Context::validation_errors() const { return g_validation_errors.load(); }

uint32_t Context::memory_type(uint32_t bits, VkMemoryPropertyFlags req, VkMemoryPropertyFlags pref) const {
  for (int pass = 0; pass < 2; ++pass) {
    VkMemoryPropertyFlags want = pass == 0 ? (req | pref) : req;
    for (uint32_t i = 0; i < mem_props_.memoryTypeCount; ++i)
      if ((bits & (1u << i)) && (mem_props_.memoryTypes[i].propertyFlags & want) == want) return i;
  }
  throw GpuError("memory_type (no memory type with the required properties)", VK_ERROR_FEATURE_NOT_PRESENT);
}

// The cache file is keyed by device and driver, so a driver update starts fresh;
// the driver also validates the blob's header itself.
void Context::load_pipeline_cache() {
  std::string dir;
  if (const char* p = std::getenv("PX_PIPELINE_CACHE")) dir = p;
  else if (const char* x = std::getenv("XDG_CACHE_HOME")) dir = std::string(x) + "/parallax";
  else if (const char* h = std::getenv("HOME")) dir = std::string(h) + "/.cache/parallax";
  std::vector<uint8_t> blob;
  if (!dir.empty() && dir != "off") {
    VkPhysicalDeviceProperties p;
    vkGetPhysicalDeviceProperties(phys_, &p);
    std::string uuid;
    for (uint8_t b : p.pipelineCacheUUID) uuid += strf("%02x", b);
    pipeline_cache_path_ =
        strf("%s/pipelines-%04x-%04x-%s.bin", dir.c_str(), p.vendorID, p.deviceID, uuid.c_str());
    std::error_code ec;
    if (std::filesystem::exists(pipeline_cache_path_, ec)) {
      try {
        blob = read_file(pipeline_cache_path_);
      } catch (const Error&) {
        blob.clear();
      }
    }
  }
  auto ci = vk_struct<VkPipelineCacheCreateInfo>(VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO);
  ci.initialDataSize = blob.size();
  ci.pInitialData = blob.empty() ? nullptr : blob.data();
  if (vkCreatePipelineCache(device_, &ci, nullptr, &pipeline_cache_) != VK_SUCCESS) {
    ci.initialDataSize = 0;
    ci.pInitialData = nullptr;
    PX_VK(vkCreatePipelineCache(device_, &ci, nullptr, &pipeline_cache_));
  }
}

void Context::save_pipeline_cache() {
  if (pipeline_cache_path_.empty() || kernels_.empty()) return;
  size_t n = 0;
  PX_VK(vkGetPipelineCacheData(device_, pipeline_cache_, &n, nullptr));
  std::vector<uint8_t> blob(n);
  PX_VK(vkGetPipelineCacheData(device_, pipeline_cache_, &n, blob.data()));
  std::filesystem::create_directories(std::filesystem::path(pipeline_cache_path_).parent_path());
  write_atomic(pipeline_cache_path_, [&](const std::filesystem::path& tmp) {
    std::ofstream f(tmp, std::ios::binary);
    f.write(reinterpret_cast<const char*>(blob.data()), std::streamsize(n));
    close_checked(f, pipeline_cache_path_);
  });
}

const Kernel& Context::kernel(const KernelDesc& desc) {
  std::string key = desc.key();
  std::lock_guard<std::mutex> lock(kernels_mu_);
  auto it = kernels_.find(key);
  if (it == kernels_.end()) it = kernels_.emplace(key, std::make_unique<Kernel>(*this, desc)).first;
  return *it->second;
}

}  // namespace gpu
}  // namespace px
