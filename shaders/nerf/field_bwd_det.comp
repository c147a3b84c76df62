#version 460
// Field backward, gradient mode 2; the body and its shapes are in field_bwd_body.glsl.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_atomic_int64 : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#define PX_GRAD_MODE 2
#include "nerf/field_bwd_body.glsl"
