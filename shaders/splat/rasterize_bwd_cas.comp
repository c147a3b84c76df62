#version 460
// Backward blending with a compare-and-swap float add (no float atomics
// needed); also the kernel of the deterministic mode, which stores instead.
#extension GL_GOOGLE_include_directive : require
#include "splat/rasterize_bwd.glsl"
void global_add(PxF32 buf, uint i, float v) {
  PxU32 u = PxU32(uvec2(buf));
  uint old = u.v[i], prev;
  do {
    prev = old;
    old = atomicCompSwap(u.v[i], prev, floatBitsToUint(uintBitsToFloat(prev) + v));
  } while (old != prev);
}
