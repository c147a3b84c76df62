// Common GLSL for every kernel: buffer-reference types over device addresses
// and the linear workgroup index for 2D grids (gpu::grid_1d on the host).
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_buffer_reference_uvec2 : require
#extension GL_EXT_scalar_block_layout : require

layout(buffer_reference, std430, buffer_reference_align = 4) buffer PxU32 { uint v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer PxF32 { float v[]; };
layout(buffer_reference, scalar, buffer_reference_align = 4) buffer PxVec3 { vec3 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer PxVec4 { vec4 v[]; };

uint px_group_index() { return gl_WorkGroupID.x + gl_WorkGroupID.y * gl_NumWorkGroups.x; }
bool px_is_null(uvec2 a) { return a.x == 0u && a.y == 0u; }
