#pragma once
// A compute kernel: an embedded SPIR-V module turned into a pipeline with the
// interface the host declares. Creation reflects the SPIR-V and refuses a
// mismatch in bindings or push-constant size, so a stale header fails loudly
// instead of corrupting memory.
//
// Buffers reach kernels two ways, chosen per kernel in its interface header:
//  - bindings 0..N-1 of set 0, storage buffers, bound with push descriptors
//    (one binding covers at most maxStorageBufferRange: 128 MiB on lavapipe);
//  - buffer device addresses inside the push-constant block, for data that
//    may exceed that range (radix sort, scan, reduce, large splat scenes).
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "gpu/spirv_reflect.h"
#include "gpu/vk.h"

namespace px::gpu {

class Context;

struct KernelDesc {
  std::string name;        // registry name, "<module>/<stem>"
  uint32_t buffers = 0;    // storage-buffer bindings 0..buffers-1 in set 0
  uint32_t push_size = 0;  // bytes; must equal the shader's push block size
  std::vector<std::pair<uint32_t, uint32_t>> spec;  // (constant_id, 32-bit value)
  // Non-zero: run with full subgroups of exactly this size (kernels whose
  // workgroup is one subgroup). Needs subgroupSizeControl when it differs.
  uint32_t subgroup_size = 0;
  std::string key() const;
};

class Kernel {
 public:
  Kernel(Context& ctx, const KernelDesc& desc);
  ~Kernel();
  Kernel(const Kernel&) = delete;
  Kernel& operator=(const Kernel&) = delete;

  const KernelDesc& desc() const { return desc_; }
  const Reflection& reflection() const { return refl_; }
  VkPipeline pipeline() const { return pipeline_; }
  VkPipelineLayout layout() const { return layout_; }

 private:
  VkDevice device_;
  KernelDesc desc_;
  Reflection refl_;
  VkDescriptorSetLayout set_layout_ = VK_NULL_HANDLE;
  VkPipelineLayout layout_ = VK_NULL_HANDLE;
  VkPipeline pipeline_ = VK_NULL_HANDLE;
};

// Checks `refl` against the host's declaration; throws px::Error naming the kernel.
void check_interface(const Reflection& refl, const KernelDesc& desc);

}  // namespace px::gpu
