#pragma once
// Minimal SPIR-V reflection: the descriptor bindings, push-constant block size
// and local size of a compute module, enough to check a kernel against what the
// host declares (niagara's parseShader does the same).
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace px::gpu {

struct Reflection {
  struct Binding {
    uint32_t set, binding;
    bool storage;  // storage buffer (true) or uniform buffer
  };
  std::vector<Binding> bindings;  // sorted by (set, binding)
  uint32_t push_size = 0;         // bytes, 0 when there is no push block
  // Workgroup size; a dimension set by local_size_x_id etc. holds the
  // constant's default and its id in local_size_spec (else -1).
  uint32_t local_size[3] = {1, 1, 1};
  int32_t local_size_spec[3] = {-1, -1, -1};
};

// Throws px::Error (naming `name`) on malformed SPIR-V.
Reflection reflect_spirv(std::span<const uint32_t> words, const std::string& name);

}  // namespace px::gpu
