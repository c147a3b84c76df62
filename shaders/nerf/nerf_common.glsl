// Shared by the nerf kernels that evaluate the field: the hash encoding, the
// SH direction encoding and bias-free matrix-vector products.
//
// Written for llvmpipe (see docs/architecture.md, NeRF): every loop here is
// fully unrolled so that
//  - activations are vec4 arrays indexed by constants only (a dynamically
//    indexed local array becomes per-lane memory);
//  - every weight and grid-geometry address is a constant plus push constants,
//    which llvmpipe loads once per subgroup and broadcasts. That holds only
//    outside control flow, so callers keep these loads out of ifs and loops
//    (no early return: dead lanes compute sample 0 and skip their stores).
// The matvec macros need `pc.weights` in the including kernel's push block.
#extension GL_EXT_control_flow_attributes : require

layout(binding = 0, std430) readonly buffer GridB { NerfGrid grid; };
// Weight chunk k (vec4 units) from vec4 offset w4 of the MLP part, by the
// caller's push-constant address pc.weights (see FieldPush).
#define PX_W4(w4, k) PxVec4(pc.weights).v[(w4) + (k)]

// ---- hash encoding -------------------------------------------------------
vec3 px_grid_coord(vec3 p) {
  float s = grid.aabb_scale;
  return clamp((p - (0.5 - 0.5 * s)) / s, 0.0, 1.0);
}

// One level's trilinear footprint: the 8 corner entries and their weights.
// Branch free (dense and hashed index both computed, then selected) so the
// level geometry loads stay uniform.
void px_level_corners(uint l, vec3 x, out uint e[8], out float wt[8]) {
  uint r = grid.res[l], off = grid.offset[l], mask = grid.size[l] - 1u;
  bool dense = grid.dense[l] != 0u;
  vec3 pos = x * grid.scale[l] + 0.5;
  vec3 f = floor(pos);
  uvec3 c = uvec3(f);
  vec3 w = pos - f;
  [[unroll]] for (uint k = 0; k < 8; ++k) {
    uvec3 o = uvec3(k & 1u, (k >> 1) & 1u, (k >> 2) & 1u);
    uvec3 cc = c + o;
    uvec3 cd = min(cc, uvec3(r - 1u));
    uint di = cd.x + cd.y * r + cd.z * r * r;
    uint hi = (cc.x ^ (cc.y * 2654435761u) ^ (cc.z * 805459861u)) & mask;
    e[k] = off + mix(hi, di, dense);
    vec3 ww = mix(1.0 - w, w, vec3(o));
    wt[k] = ww.x * ww.y * ww.z;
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
// Literal sizes (IN4, OUT4 in vec4 units), fully unrolled.
// y = W x
#define PX_MATVEC(NAME, IN4, OUT4)                                                \
  void NAME(uint w4, vec4 x[IN4], out vec4 y[OUT4]) {                             \
    [[unroll]] for (uint o4 = 0; o4 < OUT4; ++o4) {                               \
      [[unroll]] for (uint r = 0; r < 4; ++r) {                                   \
        vec4 s = vec4(0.0);                                                       \
        [[unroll]] for (uint k = 0; k < IN4; ++k) s += PX_W4(w4, (o4 * 4 + r) * IN4 + k) * x[k]; \
        y[o4][r] = (s.x + s.y) + (s.z + s.w);                                     \
      }                                                                           \
    }                                                                             \
  }
// y = W^T d
#define PX_MATVEC_T(NAME, IN4, OUT4)                                              \
  void NAME(uint w4, vec4 d[OUT4], out vec4 y[IN4]) {                             \
    [[unroll]] for (uint k = 0; k < IN4; ++k) y[k] = vec4(0.0);                   \
    [[unroll]] for (uint o4 = 0; o4 < OUT4; ++o4) {                               \
      [[unroll]] for (uint r = 0; r < 4; ++r) {                                   \
        [[unroll]] for (uint k = 0; k < IN4; ++k) y[k] += PX_W4(w4, (o4 * 4 + r) * IN4 + k) * d[o4][r]; \
      }                                                                           \
    }                                                                             \
  }
