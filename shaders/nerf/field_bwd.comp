#version 460
// Field backward, gradient mode 0; the body and its shapes are in field_bwd_body.glsl.
#extension GL_GOOGLE_include_directive : require

#define PX_GRAD_MODE 0
#include "nerf/field_bwd_body.glsl"
