#pragma once
// Measured memory-access costs of the device. On lavapipe they follow the
// host CPU, not the shader: on one 2-core Intel VM a storage-buffer binding
// word cost a third of a device-address word, on an AMD EPYC VM a scalar
// binding word cost 30 % more (docs/benchmarks.md, "Shader memory access").
// Kernels that have both variants pick by prefer_bindings().
#include <array>
#include <cstdint>

#include "gpu/stream.h"

namespace px::gpu {

class Context;

// ns per element of one read-modify-write pass (gpu/mem_probe.comp), median
// of `reps`: uvec4 by binding, uvec4 by address, uint by binding, uint by address.
std::array<double, 4> memory_costs(Context& ctx, uint32_t n, int reps);

// Whether kernels with a binding variant should use it: $PX_BINDINGS=1 or 0
// forces it; otherwise on CPU devices it is measured once per process and
// device (bindings when their uint word costs under 0.8x an address word), and
// elsewhere false (device addresses, no range limit).
bool prefer_bindings(Context& ctx);

// The variant one dispatch of such a kernel takes. bindings: 1 forces the
// binding variant (px::Error naming `what` when `largest` bytes exceed one
// binding), 0 device addresses, -1 prefer_bindings() where everything fits.
bool use_bindings(Context& ctx, int bindings, uint64_t largest, const char* what);
// Such kernels are bound either way; the address variant may see a range
// clamped to one binding (and to the buffer).
Bind clamped_bind(Context& ctx, const Buffer& b, uint64_t bytes);

}  // namespace px::gpu
