// Wide buffer-reference access: 8 or 16 bytes as one or two 64-bit
// components. llvmpipe (lavapipe) turns a buffer-reference load or store into
// one loop over the SIMD lanes per component, whatever the component's width,
// so a uvec4 moved as u64vec2 costs half the loops (measured: SGM 30 % faster).
// Needs shaderInt64; include after common/px.glsl.
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 8) buffer PxU64 { uint64_t v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxU64x2 { u64vec2 v[]; };

uvec2 px_ld8(PxU64 b, uint i) { return unpack32(b.v[i]); }
void px_st8(PxU64 b, uint i, uvec2 x) { b.v[i] = pack64(x); }
uvec4 px_ld16(PxU64x2 b, uint i) {
  u64vec2 w = b.v[i];
  return uvec4(unpack32(w.x), unpack32(w.y));
}
void px_st16(PxU64x2 b, uint i, uvec4 x) { b.v[i] = u64vec2(pack64(x.xy), pack64(x.zw)); }
