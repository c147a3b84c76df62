#include "gpu/stream.h"

#include <algorithm>

#include "core/error.h"
#include "core/log.h"
#include "gpu/context.h"

namespace px::gpu {

Groups grid_1d(const Context& ctx, uint64_t groups) {
  uint64_t xmax = std::min<uint32_t>(ctx.features().max_workgroup_count[0], 65535u);
  if (groups <= xmax) return {uint32_t(std::max<uint64_t>(groups, 1)), 1, 1};
  uint64_t y = (groups + xmax - 1) / xmax;
  if (y > ctx.features().max_workgroup_count[1])
    throw Error(strf("dispatch of %llu workgroups is too large", (unsigned long long)groups));
  return {uint32_t(xmax), uint32_t(y), 1};
}

Groups Stream::groups_for(const Kernel& k, uint64_t items) const {
  const auto& l = k.local_size();
  if (l[1] != 1 || l[2] != 1)
    throw InternalError("dispatch " + k.desc().name + ": a 1D item count for a multi-dimensional workgroup");
  if (items == 0) return {0, 1, 1};  // nothing to do: record_dispatch skips it
  return grid_1d(ctx_, (items + l[0] - 1) / l[0]);
}

Groups Stream::groups_for(const Kernel& k, Extent items) const {
  const auto& l = k.local_size();
  if (l[2] != 1) throw InternalError("dispatch " + k.desc().name + ": a 2D extent for a 3D workgroup");
  return {(items.x + l[0] - 1) / l[0], (items.y + l[1] - 1) / l[1], 1};
}

void ensure_size(Stream& s, Buffer& buf, uint64_t bytes, Memory mem) {
  if (buf.valid() && buf.size() >= bytes) return;
  if (buf.valid()) s.retire(std::move(buf));
  buf = Buffer(s.context(), bytes, mem);
}

Stream::Stream(Context& ctx) : ctx_(ctx) {
  auto ai = vk_struct<VkCommandBufferAllocateInfo>(VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO);
  ai.commandPool = ctx.command_pool();
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  PX_VK(vkAllocateCommandBuffers(ctx.device(), &ai, &cmd_));
  auto fi = vk_struct<VkFenceCreateInfo>(VK_STRUCTURE_TYPE_FENCE_CREATE_INFO);
  PX_VK(vkCreateFence(ctx.device(), &fi, nullptr, &fence_));
  if (ctx.features().timestamps) {
    auto qi = vk_struct<VkQueryPoolCreateInfo>(VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO);
    qi.queryType = VK_QUERY_TYPE_TIMESTAMP;
    qi.queryCount = max_queries_;
    PX_VK(vkCreateQueryPool(ctx.device(), &qi, nullptr, &queries_));
  }
}

Stream::~Stream() {
  if (queries_) vkDestroyQueryPool(ctx_.device(), queries_, nullptr);
  vkDestroyFence(ctx_.device(), fence_, nullptr);
  vkFreeCommandBuffers(ctx_.device(), ctx_.command_pool(), 1, &cmd_);
}

void Stream::begin_if_needed() {
  if (recording_) return;
  auto bi = vk_struct<VkCommandBufferBeginInfo>(VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO);
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  PX_VK(vkBeginCommandBuffer(cmd_, &bi));
  if (queries_) vkCmdResetQueryPool(cmd_, queries_, 0, max_queries_);
  recording_ = true;
  pending_ = 0;
  stage_names_.clear();
}

void Stream::barrier() {
  if (!pending_) return;
  auto mb = vk_struct<VkMemoryBarrier>(VK_STRUCTURE_TYPE_MEMORY_BARRIER);
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_SHADER_READ_BIT | VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_READ_BIT |
                     VK_ACCESS_TRANSFER_WRITE_BIT;
  VkPipelineStageFlags st = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT;
  vkCmdPipelineBarrier(cmd_, st, st, 0, 1, &mb, 0, nullptr, 0, nullptr);
}

void Stream::record_dispatch(const Kernel& k, Groups g, std::initializer_list<Bind> bufs, const void* push,
                             uint32_t push_size) {
  const KernelDesc& d = k.desc();
  if (bufs.size() != d.buffers)
    throw InternalError("dispatch " + d.name +
                        strf(": %zu buffers bound, kernel declares %u", bufs.size(), d.buffers));
  if (push_size != d.push_size)
    throw InternalError("dispatch " + d.name +
                        strf(": push constants are %u bytes, kernel declares %u", push_size, d.push_size));
  const Features& f = ctx_.features();
  if (g.x == 0 || g.y == 0 || g.z == 0) return;  // nothing to do
  if (g.x > f.max_workgroup_count[0] || g.y > f.max_workgroup_count[1] || g.z > f.max_workgroup_count[2])
    fail("dispatch " + d.name, strf("%ux%ux%u workgroups exceed the device limit", g.x, g.y, g.z));
  begin_if_needed();
  barrier();
  vkCmdBindPipeline(cmd_, VK_PIPELINE_BIND_POINT_COMPUTE, k.pipeline());
  if (d.buffers) {
    std::vector<VkDescriptorBufferInfo> infos;
    std::vector<VkWriteDescriptorSet> writes;
    infos.reserve(bufs.size());
    for (const Bind& b : bufs) {
      uint64_t range = b.range == VK_WHOLE_SIZE ? b.buf->size() - std::min(b.offset, b.buf->size()) : b.range;
      b.buf->check_range(b.offset, range);
      if (range > f.max_storage_buffer_range)
        fail("dispatch " + d.name,
             strf("binding %zu spans %llu bytes, over the device's %llu-byte storage range", infos.size(),
                  (unsigned long long)range, (unsigned long long)f.max_storage_buffer_range));
      infos.push_back({b.buf->handle(), b.offset, std::max<uint64_t>(range, 4)});
    }
    for (uint32_t i = 0; i < infos.size(); ++i) {
      auto w = vk_struct<VkWriteDescriptorSet>(VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET);
      w.dstBinding = i;
      w.descriptorCount = 1;
      w.descriptorType = VK_DESCRIPTOR_TYPE_STORAGE_BUFFER;
      w.pBufferInfo = &infos[i];
      writes.push_back(w);
    }
    ctx_.cmd_push_descriptor_set(cmd_, VK_PIPELINE_BIND_POINT_COMPUTE, k.layout(), 0, uint32_t(writes.size()),
                                 writes.data());
  }
  if (push_size) vkCmdPushConstants(cmd_, k.layout(), VK_SHADER_STAGE_COMPUTE_BIT, 0, push_size, push);
  vkCmdDispatch(cmd_, g.x, g.y, g.z);
  ++pending_;
  ++commands_;
}

void Stream::copy(const Buffer& src, const Buffer& dst, uint64_t bytes, uint64_t so, uint64_t dof) {
  src.check_range(so, bytes);
  dst.check_range(dof, bytes);
  if (!bytes) return;
  begin_if_needed();
  barrier();
  VkBufferCopy c{so, dof, bytes};
  vkCmdCopyBuffer(cmd_, src.handle(), dst.handle(), 1, &c);
  ++pending_;
  ++commands_;
}

void Stream::fill(const Buffer& dst, uint32_t value, uint64_t offset, uint64_t bytes) {
  if (bytes == VK_WHOLE_SIZE) bytes = dst.size() - std::min(offset, dst.size());
  dst.check_range(offset, bytes);
  if (bytes % 4 || offset % 4) fail("fill", "offset and size must be multiples of 4 bytes");
  if (!bytes) return;
  begin_if_needed();
  barrier();
  vkCmdFillBuffer(cmd_, dst.handle(), offset, bytes, value);
  ++pending_;
  ++commands_;
}

void Stream::stage(const std::string& name) {
  begin_if_needed();
  if (!queries_ || stage_names_.size() + 1 >= max_queries_) return;
  barrier();
  pending_ = 0;
  vkCmdWriteTimestamp(cmd_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, queries_, uint32_t(stage_names_.size()));
  stage_names_.push_back(name);
}

void Stream::submit_and_wait() {
  if (!recording_) return;
  uint32_t nq = 0;
  if (queries_ && !stage_names_.empty()) {
    barrier();
    nq = uint32_t(stage_names_.size()) + 1;
    vkCmdWriteTimestamp(cmd_, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT, queries_, nq - 1);
  }
  // Make shader and transfer writes visible to host reads of mapped memory.
  auto mb = vk_struct<VkMemoryBarrier>(VK_STRUCTURE_TYPE_MEMORY_BARRIER);
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_HOST_READ_BIT;
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_HOST_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
  PX_VK(vkEndCommandBuffer(cmd_));
  recording_ = false;
  auto si = vk_struct<VkSubmitInfo>(VK_STRUCTURE_TYPE_SUBMIT_INFO);
  si.commandBufferCount = 1;
  si.pCommandBuffers = &cmd_;
  PX_VK(vkQueueSubmit(ctx_.queue(), 1, &si, fence_));
  PX_VK(vkWaitForFences(ctx_.device(), 1, &fence_, VK_TRUE, UINT64_MAX));
  PX_VK(vkResetFences(ctx_.device(), 1, &fence_));
  PX_VK(vkResetCommandBuffer(cmd_, 0));
  retired_.clear();
  timings_.clear();
  if (nq) {
    std::vector<uint64_t> ts(nq);
    PX_VK(vkGetQueryPoolResults(ctx_.device(), queries_, 0, nq, nq * 8, ts.data(), 8,
                                VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WAIT_BIT));
    double period = ctx_.features().timestamp_period_ns * 1e-6;
    for (uint32_t i = 0; i + 1 < nq; ++i)
      timings_.push_back({stage_names_[i], double(ts[i + 1] - ts[i]) * period});
  }
}

double Stream::total_ms() const {
  double t = 0;
  for (auto& [n, ms] : timings_) t += ms;
  return t;
}

}  // namespace px::gpu
