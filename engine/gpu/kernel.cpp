#include "gpu/kernel.h"

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/registry.h"

namespace px::gpu {

std::string KernelDesc::key() const {
  std::string k = name + strf("|b%u|p%u|s%u", buffers, push_size, subgroup_size);
  for (auto& [id, v] : spec) k += strf("|%u=%u", id, v);
  return k;
}

void check_interface(const Reflection& r, const KernelDesc& d) {
  std::string where = "kernel " + d.name;
  if (r.push_size != d.push_size)
    fail(where, strf("push constants: shader block is %u bytes, host declares %u", r.push_size, d.push_size));
  std::string have;
  for (auto& b : r.bindings) have += strf(" %u.%u%s", b.set, b.binding, b.storage ? "" : "(uniform)");
  bool ok = r.bindings.size() == d.buffers;
  for (uint32_t i = 0; ok && i < r.bindings.size(); ++i)
    ok = r.bindings[i].set == 0 && r.bindings[i].binding == i && r.bindings[i].storage;
  if (!ok)
    fail(where, strf("bindings: host declares %u storage buffers at set 0, bindings 0..%d; shader has [%s ]",
                     d.buffers, int(d.buffers) - 1, have.c_str()));
}

Kernel::Kernel(Context& ctx, const KernelDesc& desc) : device_(ctx.device()), desc_(desc) {
  auto words = find_spirv(desc.name);
  refl_ = reflect_spirv(words, desc.name);
  check_interface(refl_, desc);
  const Features& f = ctx.features();
  if (desc.push_size > f.max_push_constants)
    fail("kernel " + desc.name, strf("push constants: %u bytes exceed the device's %u", desc.push_size,
                                     f.max_push_constants));

  std::vector<VkDescriptorSetLayoutBinding> binds(desc.buffers);
  for (uint32_t i = 0; i < desc.buffers; ++i)
    binds[i] = {i, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr};
  VkDescriptorSetLayoutCreateInfo sl{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  sl.flags = VK_DESCRIPTOR_SET_LAYOUT_CREATE_PUSH_DESCRIPTOR_BIT_KHR;
  sl.bindingCount = desc.buffers;
  sl.pBindings = binds.data();
  PX_VK(vkCreateDescriptorSetLayout(device_, &sl, nullptr, &set_layout_));

  VkPushConstantRange pr{VK_SHADER_STAGE_COMPUTE_BIT, 0, desc.push_size};
  VkPipelineLayoutCreateInfo pl{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pl.setLayoutCount = 1;
  pl.pSetLayouts = &set_layout_;
  pl.pushConstantRangeCount = desc.push_size ? 1 : 0;
  pl.pPushConstantRanges = &pr;
  PX_VK(vkCreatePipelineLayout(device_, &pl, nullptr, &layout_));

  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = words.size() * 4;
  mi.pCode = words.data();
  VkShaderModule module;
  PX_VK(vkCreateShaderModule(device_, &mi, nullptr, &module));

  std::vector<VkSpecializationMapEntry> entries;
  std::vector<uint32_t> values;
  for (auto& [id, v] : desc.spec) {
    entries.push_back({id, uint32_t(values.size() * 4), 4});
    values.push_back(v);
  }
  VkSpecializationInfo si{uint32_t(entries.size()), entries.data(), values.size() * 4, values.data()};

  VkPipelineShaderStageRequiredSubgroupSizeCreateInfo rs{
      VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_REQUIRED_SUBGROUP_SIZE_CREATE_INFO};
  VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  ci.stage = {VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO};
  ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  ci.stage.module = module;
  ci.stage.pName = "main";
  ci.stage.pSpecializationInfo = entries.empty() ? nullptr : &si;
  if (desc.subgroup_size) {
    if (desc.subgroup_size < f.min_subgroup_size || desc.subgroup_size > f.max_subgroup_size)
      fail("kernel " + desc.name, strf("subgroup size %u outside the device's %u..%u", desc.subgroup_size,
                                       f.min_subgroup_size, f.max_subgroup_size));
    if (f.subgroup_size_control) {
      rs.requiredSubgroupSize = desc.subgroup_size;
      ci.stage.pNext = &rs;
      ci.stage.flags = VK_PIPELINE_SHADER_STAGE_CREATE_REQUIRE_FULL_SUBGROUPS_BIT;
    }
  }
  ci.layout = layout_;
  VkResult r = vkCreateComputePipelines(device_, ctx.pipeline_cache(), 1, &ci, nullptr, &pipeline_);
  vkDestroyShaderModule(device_, module, nullptr);
  if (r != VK_SUCCESS) throw GpuError("vkCreateComputePipelines(" + desc.name + ")", r);
}

Kernel::~Kernel() {
  vkDestroyPipeline(device_, pipeline_, nullptr);
  vkDestroyPipelineLayout(device_, layout_, nullptr);
  vkDestroyDescriptorSetLayout(device_, set_layout_, nullptr);
}

}  // namespace px::gpu
