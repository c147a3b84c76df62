#include "gpu/kernel.h"

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"
#include "gpu/registry.h"

namespace px::gpu {

namespace {
[[noreturn]] void mismatch(const std::string& kernel, const std::string& what) {
  throw InternalError("kernel " + kernel + ": " + what);
}
}  // namespace

std::string KernelDesc::key() const {
  std::string k =
      name + strf("|b%u|p%u|s%u|l%ux%ux%u", buffers, push_size, subgroup_size, local[0], local[1], local[2]);
  for (auto& [id, v] : spec) k += strf("|%u=%u", id, v);
  return k;
}

void check_interface(const Reflection& r, const KernelDesc& d) {
  const std::string& where = d.name;
  if (r.push_size != d.push_size)
    mismatch(where,
             strf("push constants: shader block is %u bytes, host declares %u", r.push_size, d.push_size));
  std::string have;
  for (auto& b : r.bindings) have += strf(" %u.%u%s", b.set, b.binding, b.storage ? "" : "(uniform)");
  bool ok = r.bindings.size() == d.buffers;
  for (uint32_t i = 0; ok && i < r.bindings.size(); ++i)
    ok = r.bindings[i].set == 0 && r.bindings[i].binding == i && r.bindings[i].storage;
  if (!ok)
    mismatch(where,
             strf("bindings: host declares %u storage buffers at set 0, bindings 0..%d; shader has [%s ]",
                  d.buffers, int(d.buffers) - 1, have.c_str()));
  for (int i = 0; i < 3; ++i) {
    bool from_spec = r.local_size_spec[i] >= 0;
    if (d.local[i] == 0 && !from_spec)
      mismatch(where, strf("workgroup size: host declares dimension %d specialised, shader fixes it at %u", i,
                           r.local_size[i]));
    if (d.local[i] != 0 && (from_spec || r.local_size[i] != d.local[i]))
      mismatch(where, strf("workgroup size: host declares %u in dimension %d, shader has %s%u", d.local[i], i,
                           from_spec ? "a specialization constant defaulting to " : "", r.local_size[i]));
  }
}

Kernel::Kernel(Context& ctx, const KernelDesc& desc)
    : desc_(desc), set_layout_(ctx.device()), layout_(ctx.device()), pipeline_(ctx.device()) {
  VkDevice device = ctx.device();
  auto words = find_spirv(desc.name);
  refl_ = reflect_spirv(words, desc.name);
  check_interface(refl_, desc);
  for (int i = 0; i < 3; ++i) {
    local_[i] = refl_.local_size[i];
    for (auto& [id, v] : desc.spec)
      if (refl_.local_size_spec[i] == int32_t(id)) local_[i] = v;
  }
  const Features& f = ctx.features();
  if (desc.push_size > f.max_push_constants)
    fail("kernel " + desc.name,
         strf("push constants: %u bytes exceed the device's %u", desc.push_size, f.max_push_constants));

  std::vector<VkDescriptorSetLayoutBinding> binds(desc.buffers);
  for (uint32_t i = 0; i < desc.buffers; ++i)
    binds[i] = {i, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, 1, VK_SHADER_STAGE_COMPUTE_BIT, nullptr};
  auto sl = vk_struct<VkDescriptorSetLayoutCreateInfo>(VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO);
  sl.flags = VK_DESCRIPTOR_SET_LAYOUT_CREATE_PUSH_DESCRIPTOR_BIT_KHR;
  sl.bindingCount = desc.buffers;
  sl.pBindings = binds.data();
  PX_VK(vkCreateDescriptorSetLayout(device, &sl, nullptr, set_layout_.out()));

  VkPushConstantRange pr{VK_SHADER_STAGE_COMPUTE_BIT, 0, desc.push_size};
  auto pl = vk_struct<VkPipelineLayoutCreateInfo>(VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO);
  pl.setLayoutCount = 1;
  VkDescriptorSetLayout set_layout = set_layout_.get();
  pl.pSetLayouts = &set_layout;
  pl.pushConstantRangeCount = desc.push_size ? 1 : 0;
  pl.pPushConstantRanges = &pr;
  PX_VK(vkCreatePipelineLayout(device, &pl, nullptr, layout_.out()));

  auto mi = vk_struct<VkShaderModuleCreateInfo>(VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO);
  mi.codeSize = words.size() * 4;
  mi.pCode = words.data();
  Owned<VkShaderModule, vkDestroyShaderModule> module(device);
  PX_VK(vkCreateShaderModule(device, &mi, nullptr, module.out()));

  std::vector<VkSpecializationMapEntry> entries;
  std::vector<uint32_t> values;
  for (auto& [id, v] : desc.spec) {
    entries.push_back({id, uint32_t(values.size() * 4), 4});
    values.push_back(v);
  }
  VkSpecializationInfo si{uint32_t(entries.size()), entries.data(), values.size() * 4, values.data()};

  auto rs = vk_struct<VkPipelineShaderStageRequiredSubgroupSizeCreateInfo>(
      VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_REQUIRED_SUBGROUP_SIZE_CREATE_INFO);
  auto ci = vk_struct<VkComputePipelineCreateInfo>(VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO);
  ci.stage = vk_struct<VkPipelineShaderStageCreateInfo>(VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO);
  ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  ci.stage.module = module.get();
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
  ci.layout = layout_.get();
  VkResult r = vkCreateComputePipelines(device, ctx.pipeline_cache(), 1, &ci, nullptr, pipeline_.out());
  if (r != VK_SUCCESS) throw GpuError("vkCreateComputePipelines(" + desc.name + ")", r);
}

}  // namespace px::gpu
