#version 460
// Field backward, gradient mode 1; the body and its shapes are in field_bwd_body.glsl.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_shader_atomic_float : require
#define PX_GRAD_MODE 1
#include "nerf/field_bwd_body.glsl"
