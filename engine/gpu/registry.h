#pragma once
// Kernels embedded at build time (cmake/PxShaders.cmake), found by
// "<module>/<file stem>", e.g. "gpu/radix_scatter".
#include <cstdint>
#include <span>
#include <string_view>

namespace px::gpu {

struct EmbeddedKernel {
  const char* name;
  const uint32_t* words;
  size_t count;  // 32-bit words
};

// Sorted by name. Defined in the generated kernel_registry.cpp.
std::span<const EmbeddedKernel> embedded_kernels();

// Throws px::Error when no kernel has that name.
std::span<const uint32_t> find_spirv(std::string_view name);

}  // namespace px::gpu
