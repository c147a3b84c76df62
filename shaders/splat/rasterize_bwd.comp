#version 460
// Backward blending with native float atomics (shaderBufferFloat32AtomicAdd).
// The body is rasterize_bwd.glsl; rasterize_bwd_cas is the same kernel with a
// compare-and-swap add for devices without float atomics.
#extension GL_EXT_shader_atomic_float : require
#extension GL_GOOGLE_include_directive : require
#include "splat/rasterize_bwd.glsl"
void global_add(PxF32 buf, uint i, float v) { atomicAdd(buf.v[i], v); }
