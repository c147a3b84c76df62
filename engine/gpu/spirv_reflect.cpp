#include "gpu/spirv_reflect.h"

#include <algorithm>
#include <functional>
#include <unordered_map>

#include "core/error.h"
#include "core/log.h"

namespace px::gpu {
namespace {

enum Op : uint32_t {
  OpExecutionMode = 16,
  OpTypeInt = 21,
  OpTypeFloat = 22,
  OpTypeVector = 23,
  OpTypeMatrix = 24,
  OpTypeArray = 28,
  OpTypeStruct = 30,
  OpTypePointer = 32,
  OpConstant = 43,
  OpSpecConstant = 50,
  OpSpecConstantComposite = 51,
  OpVariable = 59,
  OpDecorate = 71,
  OpMemberDecorate = 72,
};
enum Decoration : uint32_t {
  DecBufferBlock = 3,
  DecArrayStride = 6,
  DecMatrixStride = 7,
  DecBuiltIn = 11,
  DecSpecId = 1,
  DecBinding = 33,
  DecSet = 34,
  DecOffset = 35
};
enum StorageClass : uint32_t { SCUniform = 2, SCPushConstant = 9, SCStorageBuffer = 12, SCPhysical = 5349 };

struct Id {
  uint32_t op = 0;
  std::vector<uint32_t> args;  // operands after the result id
  uint32_t binding = ~0u, set = ~0u, array_stride = 0, matrix_stride = 0, spec_id = ~0u;
  bool buffer_block = false, workgroup_size = false;
  std::unordered_map<uint32_t, uint32_t> member_offset;
};

}  // namespace

Reflection reflect_spirv(std::span<const uint32_t> w, const std::string& name) {
  auto bad = [&](const char* what) { fail("kernel " + name, std::string("SPIR-V: ") + what); };
  if (w.size() < 5 || w[0] != 0x07230203u) bad("bad magic or header");
  const uint32_t bound = w[3];
  if (bound == 0 || bound > (1u << 22)) bad("bad id bound");
  std::vector<Id> ids(bound);
  auto id = [&](uint32_t i) -> Id& {
    if (i >= bound) bad("id out of range");
    return ids[i];
  };
  Reflection r;
  uint32_t wg_id = 0;  // the specialised WorkgroupSize composite, if any
  for (size_t i = 5; i < w.size();) {
    uint32_t op = w[i] & 0xffff, len = w[i] >> 16;
    if (len == 0 || i + len > w.size()) bad("truncated instruction");
    const uint32_t* a = &w[i + 1];
    switch (op) {
      case OpDecorate:
        if (len >= 3) {
          Id& t = id(a[0]);
          uint32_t d = a[1], v = len >= 4 ? a[2] : 0;
          if (d == DecBinding) t.binding = v;
          if (d == DecSet) t.set = v;
          if (d == DecArrayStride) t.array_stride = v;
          if (d == DecBufferBlock) t.buffer_block = true;
          if (d == DecBuiltIn && v == 25) t.workgroup_size = true;
          if (d == DecSpecId) t.spec_id = v;
        }
        break;
      case OpMemberDecorate:
        if (len >= 5 && a[2] == DecOffset) id(a[0]).member_offset[a[1]] = a[3];
        if (len >= 5 && a[2] == DecMatrixStride) id(a[0]).matrix_stride = a[3];
        break;
      case OpExecutionMode:
        if (len >= 6 && a[1] == 17) std::copy(a + 2, a + 5, r.local_size);
        break;
      case OpTypeInt:
      case OpTypeFloat:
      case OpTypeVector:
      case OpTypeMatrix:
      case OpTypeArray:
      case OpTypeStruct:
      case OpTypePointer: {
        Id& t = id(a[0]);
        t.op = op;
        t.args.assign(a + 1, a + len - 1);
        break;
      }
      case OpConstant:
      case OpSpecConstant:
      case OpSpecConstantComposite:
      case OpVariable: {
        if (len < 3) bad("short instruction");
        Id& t = id(a[1]);
        t.op = op;
        t.args.assign(a, a + len - 1);  // [type, result, ...]
        if (op == OpSpecConstantComposite && t.workgroup_size) wg_id = a[1];
        break;
      }
      default:
        break;
    }
    i += len;
  }

  // Byte size of a type as laid out in a block (offsets and strides are explicit).
  std::function<uint32_t(uint32_t, int)> size_of = [&](uint32_t tid, int depth) -> uint32_t {
    if (depth > 16) bad("type nesting too deep");
    const Id& t = id(tid);
    switch (t.op) {
      case OpTypeInt:
      case OpTypeFloat:
        return t.args.empty() ? 0 : t.args[0] / 8;
      case OpTypeVector:
        return t.args.size() < 2 ? 0 : size_of(t.args[0], depth + 1) * t.args[1];
      case OpTypeMatrix:
        return t.args.size() < 2 ? 0 : size_of(t.args[0], depth + 1) * t.args[1];
      case OpTypePointer:
        return t.args.size() >= 1 && t.args[0] == SCPhysical ? 8 : 0;
      case OpTypeArray: {
        if (t.args.size() < 2) return 0;
        const Id& n = id(t.args[1]);
        uint32_t count = n.args.size() >= 3 ? n.args[2] : 0;
        uint32_t stride = t.array_stride ? t.array_stride : size_of(t.args[0], depth + 1);
        return count * stride;
      }
      case OpTypeStruct: {
        uint32_t end = 0;
        for (uint32_t m = 0; m < t.args.size(); ++m) {
          auto it = t.member_offset.find(m);
          uint32_t off = it == t.member_offset.end() ? 0 : it->second;
          end = std::max(end, off + size_of(t.args[m], depth + 1));
        }
        return end;
      }
      default:
        return 0;
    }
  };

  // A specialised workgroup size overrides the LocalSize execution mode.
  if (wg_id) {
    const Id& wg = id(wg_id);
    if (wg.args.size() != 5) bad("WorkgroupSize is not a 3-component composite");
    for (int d = 0; d < 3; ++d) {
      const Id& c = id(wg.args[2 + d]);
      if ((c.op != OpConstant && c.op != OpSpecConstant) || c.args.size() < 3) bad("WorkgroupSize component");
      r.local_size[d] = c.args[2];
      if (c.op == OpSpecConstant && c.spec_id != ~0u) r.local_size_spec[d] = int32_t(c.spec_id);
    }
  }

  for (uint32_t v = 0; v < bound; ++v) {
    const Id& var = ids[v];
    if (var.op != OpVariable || var.args.size() < 3) continue;
    uint32_t sc = var.args[2];
    const Id& ptr = id(var.args[0]);
    if (ptr.op != OpTypePointer || ptr.args.size() < 2) bad("variable without pointer type");
    uint32_t pointee = ptr.args[1];
    if (sc == SCPushConstant) {
      r.push_size = size_of(pointee, 0);
    } else if (sc == SCStorageBuffer || sc == SCUniform) {
      if (var.binding == ~0u) continue;
      bool storage = sc == SCStorageBuffer || id(pointee).buffer_block;
      r.bindings.push_back({var.set == ~0u ? 0 : var.set, var.binding, storage});
    }
  }
  std::sort(r.bindings.begin(), r.bindings.end(),
            [](auto& a, auto& b) { return a.set != b.set ? a.set < b.set : a.binding < b.binding; });
  return r;
}

}  // namespace px::gpu
