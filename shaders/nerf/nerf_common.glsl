// Shared by the nerf kernels that evaluate the field: the hash encoding, the
// SH direction encoding and register-blocked bias-free matrix-vector products.
// Activations are arrays of vec4 in registers; weights are read as vec4 rows
// from binding 1 (uniform across the subgroup, so drivers broadcast them).
#extension GL_EXT_control_flow_attributes : require

layout(binding = 0, std430) readonly buffer GridB { NerfGrid grid; };
layout(binding = 1, std430) readonly buffer ParamsB { vec4 P4[]; };

// ---- hash encoding -------------------------------------------------------
vec3 px_grid_coord(vec3 p) {
  float s = grid.aabb_scale;
  return clamp((p - (0.5 - 0.5 * s)) / s, 0.0, 1.0);
}

uint px_grid_index(uint l, uvec3 c) {
  uint r = grid.res[l];
  uint idx;
  if (grid.dense[l] != 0u) {
    c = min(c, uvec3(r - 1u));
    idx = c.x + c.y * r + c.z * r * r;
  } else {
    idx = (c.x ^ (c.y * 2654435761u) ^ (c.z * 805459861u)) & (grid.size[l] - 1u);
  }
  return grid.offset[l] + idx;
}

vec2 px_grid_entry(uint e) {
  vec4 q = P4[e >> 1];
  return (e & 1u) == 0u ? q.xy : q.zw;
}

// Per level: corner cell and trilinear fractions.
void px_level_cell(uint l, vec3 x, out uvec3 c, out vec3 w) {
  vec3 pos = x * grid.scale[l] + 0.5;
  vec3 f = floor(pos);
  c = uvec3(f);
  w = pos - f;
}

void px_encode(vec3 p, out vec4 enc[8]) {
  vec3 x = px_grid_coord(p);
  [[dont_unroll]] for (uint l2 = 0; l2 < 8; ++l2) {
    vec4 acc = vec4(0.0);
    [[unroll]] for (uint h = 0; h < 2; ++h) {
      uint l = l2 * 2 + h;
      uvec3 c;
      vec3 w;
      px_level_cell(l, x, c, w);
      vec2 f = vec2(0.0);
      [[dont_unroll]] for (uint k = 0; k < 8; ++k) {
        uvec3 o = uvec3(k & 1u, (k >> 1) & 1u, (k >> 2) & 1u);
        vec3 ww = mix(1.0 - w, w, vec3(o));
        f += (ww.x * ww.y * ww.z) * px_grid_entry(px_grid_index(l, c + o));
      }
      if (h == 0) acc.xy = f;
      else acc.zw = f;
    }
    enc[l2] = acc;
  }
}

// ---- SH degree 4 (16 real coefficients) of a unit direction ----------------
void px_sh4(vec3 d, out vec4 sh[4]) {
  float x = d.x, y = d.y, z = d.z;
  float xx = x * x, yy = y * y, zz = z * z;
  sh[0] = vec4(0.28209479177387814, -0.48860251190291987 * y, 0.48860251190291987 * z, -0.48860251190291987 * x);
  sh[1] = vec4(1.0925484305920792 * x * y, -1.0925484305920792 * y * z, 0.94617469575755997 * zz - 0.31539156525251999,
               -1.0925484305920792 * x * z);
  sh[2] = vec4(0.54627421529603959 * (xx - yy), 0.59004358992664352 * y * (yy - 3.0 * xx),
               2.8906114426405538 * x * y * z, 0.45704579946446572 * y * (1.0 - 5.0 * zz));
  sh[3] = vec4(0.3731763325901154 * z * (5.0 * zz - 3.0), 0.45704579946446572 * x * (1.0 - 5.0 * zz),
               1.4453057213202769 * z * (xx - yy), 0.59004358992664352 * x * (3.0 * yy - xx));
}

// ---- matrix-vector products, W[out][in] row-major at vec4 offset w4 --------
// y = W x   (IN4, OUT4 in vec4 units)
#define PX_MATVEC(NAME, IN4, OUT4)                                             \
  void NAME(uint w4, vec4 x[IN4], out vec4 y[OUT4]) {                          \
    [[dont_unroll]] for (uint o4 = 0; o4 < OUT4; ++o4) {                            \
      vec4 acc;                                                                \
      [[unroll]] for (uint r = 0; r < 4; ++r) {                                \
        vec4 s = vec4(0.0);                                                    \
        [[unroll]] for (uint k = 0; k < IN4; ++k) s += P4[w4 + (o4 * 4 + r) * IN4 + k] * x[k]; \
        acc[r] = (s.x + s.y) + (s.z + s.w);                                    \
      }                                                                        \
      y[o4] = acc;                                                             \
    }                                                                          \
  }
// y = W^T d
#define PX_MATVEC_T(NAME, IN4, OUT4)                                           \
  void NAME(uint w4, vec4 d[OUT4], out vec4 y[IN4]) {                          \
    [[unroll]] for (uint k = 0; k < IN4; ++k) y[k] = vec4(0.0);                \
    [[dont_unroll]] for (uint o4 = 0; o4 < OUT4; ++o4) {                            \
      [[unroll]] for (uint r = 0; r < 4; ++r) {                                \
        float dv = d[o4][r];                                                   \
        [[unroll]] for (uint k = 0; k < IN4; ++k) y[k] += P4[w4 + (o4 * 4 + r) * IN4 + k] * dv; \
      }                                                                        \
    }                                                                          \
  }

PX_MATVEC(px_mv_8_16, 8, 16)    // 32 -> 64
PX_MATVEC(px_mv_16_4, 16, 4)    // 64 -> 16
PX_MATVEC(px_mv_16_16, 16, 16)  // 64 -> 64
PX_MATVEC(px_mv_16_1, 16, 1)    // 64 -> 4

layout(binding = 2, std430) readonly buffer SamplesB { vec4 smp[]; };  // [cap] 2 x vec4
