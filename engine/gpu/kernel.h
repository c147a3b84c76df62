#pragma once
// A compute kernel: an embedded SPIR-V module turned into a pipeline with the
// interface the host declares. Creation reflects the SPIR-V and refuses a
// mismatch in bindings, push-constant size or workgroup size (an
// InternalError), so a stale header fails loudly instead of corrupting memory.
//
// Kernels are declared once, in their module's interface header, as a
// `shaderio::KernelDecl<Push>` (shaders/common/interface.h), and obtained with
// `ctx.kernel(kDecl, spec)`. The typed handle only dispatches with its own
// push type, and `Stream::dispatch(k, items, ...)` takes the group count from
// the workgroup size.
//
// Buffers reach kernels two ways, chosen per kernel in its interface header:
//  - bindings 0..N-1 of set 0, storage buffers, bound with push descriptors
//    (one binding covers at most maxStorageBufferRange: 128 MiB on lavapipe);
//  - buffer device addresses inside the push-constant block, for data that
//    may exceed that range (radix sort, scan, reduce, large splat scenes).
#include <array>
#include <cstdint>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include "common/interface.h"
#include "gpu/spirv_reflect.h"
#include "gpu/vk.h"

namespace px::gpu {

class Context;

// Specialization constants: (constant_id, 32-bit value).
using Spec = std::vector<std::pair<uint32_t, uint32_t>>;

struct KernelDesc {
  std::string name;        // registry name, "<module>/<stem>"
  uint32_t buffers = 0;    // storage-buffer bindings 0..buffers-1 in set 0
  uint32_t push_size = 0;  // bytes; must equal the shader's push block size
  Spec spec;
  // Non-zero: run with full subgroups of exactly this size (kernels whose
  // workgroup is one subgroup). Needs subgroupSizeControl when it differs.
  uint32_t subgroup_size = 0;
  // Declared workgroup size; 0 = set by a specialization constant.
  std::array<uint32_t, 3> local{};
  std::string key() const;
};

class Kernel {
 public:
  Kernel(Context& ctx, const KernelDesc& desc);
  Kernel(const Kernel&) = delete;
  Kernel& operator=(const Kernel&) = delete;

  const KernelDesc& desc() const { return desc_; }
  const Reflection& reflection() const { return refl_; }
  VkPipeline pipeline() const { return pipeline_.get(); }
  VkPipelineLayout layout() const { return layout_.get(); }
  // The workgroup size the pipeline runs with (specialization applied).
  const std::array<uint32_t, 3>& local_size() const { return local_; }

 private:
  KernelDesc desc_;
  Reflection refl_;
  std::array<uint32_t, 3> local_{1, 1, 1};
  Owned<VkDescriptorSetLayout, vkDestroyDescriptorSetLayout> set_layout_;
  Owned<VkPipelineLayout, vkDestroyPipelineLayout> layout_;
  Owned<VkPipeline, vkDestroyPipeline> pipeline_;
};

// A kernel whose push constants are of type P (shaderio::NoPush for none).
template <class P>
struct TypedKernel {
  const Kernel* kernel;
  const Kernel& operator*() const { return *kernel; }
  const Kernel* operator->() const { return kernel; }
};

template <class P>
KernelDesc describe(const shaderio::KernelDecl<P>& d, Spec spec = {}, uint32_t subgroup_size = 0) {
  constexpr uint32_t push = std::is_same_v<P, shaderio::NoPush> ? 0 : uint32_t(sizeof(P));
  return {d.name, d.buffers, push, std::move(spec), subgroup_size, {d.local[0], d.local[1], d.local[2]}};
}

// Checks `refl` against the host's declaration; throws InternalError naming the kernel.
void check_interface(const Reflection& refl, const KernelDesc& desc);

}  // namespace px::gpu
