// Shared GLSL for the splat kernels: the frame buffer, parameter access,
// quaternion rotation, SH basis and its derivative, tile rectangles.
layout(buffer_reference, scalar, buffer_reference_align = 8) buffer PxSplatFrame { SplatFrame f; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer PxF32a { float v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer PxProjected { ProjectedSplat v[]; };

// The projection record of Gaussian g (ProjectedSplat, splat_interface.h).
ProjectedSplat splat_load_projected(uvec2 proj, uint g) { return PxProjected(proj).v[g]; }
// The fields blending reads, field by field (the extents are not loaded):
// (x, y, depth, opacity), (conic a, b, c, 0), (r, g, b, 0).
void splat_load_blend(uvec2 proj, uint g, out vec4 a, out vec4 b, out vec4 c) {
  PxProjected p = PxProjected(proj);
  a = vec4(p.v[g].x, p.v[g].y, p.v[g].depth, p.v[g].opacity);
  b = vec4(p.v[g].conic_a, p.v[g].conic_b, p.v[g].conic_c, 0.);
  c = vec4(p.v[g].r, p.v[g].g, p.v[g].b, 0.);
}
void splat_store_projected(uvec2 proj, uint g, ProjectedSplat p) { PxProjected(proj).v[g] = p; }

vec3 ld3(uvec2 a, uint i) { PxF32 b = PxF32(a); return vec3(b.v[3 * i], b.v[3 * i + 1], b.v[3 * i + 2]); }
vec4 ld4(uvec2 a, uint i) { PxF32 b = PxF32(a); return vec4(b.v[4 * i], b.v[4 * i + 1], b.v[4 * i + 2], b.v[4 * i + 3]); }

// Rows of R as a GLSL mat3 (column-major): M[c][r] = R[r][c].
mat3 cam_rot(in SplatFrame F) {
  return transpose(mat3(F.rot[0], F.rot[1], F.rot[2], F.rot[3], F.rot[4], F.rot[5], F.rot[6], F.rot[7], F.rot[8]));
}

// Rotation of a unit quaternion (w x y z).
mat3 quat_rot(vec4 q) {
  float w = q.x, x = q.y, y = q.z, z = q.w;
  return transpose(mat3(1. - 2. * (y * y + z * z), 2. * (x * y - w * z), 2. * (x * z + w * y),
                        2. * (x * y + w * z), 1. - 2. * (x * x + z * z), 2. * (y * z - w * x),
                        2. * (x * z - w * y), 2. * (y * z + w * x), 1. - 2. * (x * x + y * y)));
}

const float SH_C0 = 0.28209479177387814;
const float SH_C1 = 0.4886025119029199;
const float SH_C2[5] = float[5](1.0925484305920792, -1.0925484305920792, 0.31539156525252005, -1.0925484305920792,
                                0.5462742152960396);
const float SH_C3[7] = float[7](-0.5900435899266435, 2.890611442640554, -0.4570457994644658, 0.3731763325901154,
                                -0.4570457994644658, 1.445305721320277, -0.5900435899266435);

// Real SH basis up to degree 3 at unit direction d (the reference's signs).
void sh_basis(vec3 d, uint deg, out float b[16]) {
  for (int k = 0; k < 16; ++k) b[k] = 0.;
  b[0] = SH_C0;
  if (deg < 1u) return;
  float x = d.x, y = d.y, z = d.z;
  b[1] = -SH_C1 * y; b[2] = SH_C1 * z; b[3] = -SH_C1 * x;
  if (deg < 2u) return;
  float xx = x * x, yy = y * y, zz = z * z;
  b[4] = SH_C2[0] * x * y; b[5] = SH_C2[1] * y * z; b[6] = SH_C2[2] * (2. * zz - xx - yy);
  b[7] = SH_C2[3] * x * z; b[8] = SH_C2[4] * (xx - yy);
  if (deg < 3u) return;
  b[9] = SH_C3[0] * y * (3. * xx - yy); b[10] = SH_C3[1] * x * y * z; b[11] = SH_C3[2] * y * (4. * zz - xx - yy);
  b[12] = SH_C3[3] * z * (2. * zz - 3. * xx - 3. * yy); b[13] = SH_C3[4] * x * (4. * zz - xx - yy);
  b[14] = SH_C3[5] * z * (xx - yy); b[15] = SH_C3[6] * x * (xx - 3. * yy);
}

// d b_k / d dir, for k = 0..15.
void sh_basis_grad(vec3 d, uint deg, out vec3 g[16]) {
  for (int k = 0; k < 16; ++k) g[k] = vec3(0.);
  if (deg < 1u) return;
  float x = d.x, y = d.y, z = d.z;
  g[1] = vec3(0., -SH_C1, 0.); g[2] = vec3(0., 0., SH_C1); g[3] = vec3(-SH_C1, 0., 0.);
  if (deg < 2u) return;
  float xx = x * x, yy = y * y, zz = z * z;
  g[4] = SH_C2[0] * vec3(y, x, 0.);
  g[5] = SH_C2[1] * vec3(0., z, y);
  g[6] = SH_C2[2] * vec3(-2. * x, -2. * y, 4. * z);
  g[7] = SH_C2[3] * vec3(z, 0., x);
  g[8] = SH_C2[4] * vec3(2. * x, -2. * y, 0.);
  if (deg < 3u) return;
  g[9] = SH_C3[0] * vec3(6. * x * y, 3. * xx - 3. * yy, 0.);
  g[10] = SH_C3[1] * vec3(y * z, x * z, x * y);
  g[11] = SH_C3[2] * vec3(-2. * x * y, 4. * zz - xx - 3. * yy, 8. * y * z);
  g[12] = SH_C3[3] * vec3(-6. * x * z, -6. * y * z, 6. * zz - 3. * xx - 3. * yy);
  g[13] = SH_C3[4] * vec3(4. * zz - 3. * xx - yy, -2. * x * y, 8. * x * z);
  g[14] = SH_C3[5] * vec3(2. * x * z, -2. * y * z, xx - yy);
  g[15] = SH_C3[6] * vec3(3. * xx - 3. * yy, -6. * x * y, 0.);
}

// Half extents in pixels of the box outside which alpha = op G < 1/255, so
// no pixel there blends: G >= 1/(255 op) <=> d^T S^-1 d <= 2 ln(255 op), whose
// box is sqrt(tau S_xx) by sqrt(tau S_yy). Capped by the reference's 3-sigma
// circle; (0, 0) when op < 1/255. Fewer tiles than the circle alone, and the
// same image. a, c: the 2D covariance diagonal; lam its largest eigenvalue.
float splat_tau(float op) { return 2. * log(255. * op); }
vec2 splat_extent(float op, float a, float c, float lam) {
  float tau = splat_tau(op);
  if (!(tau > 0.)) return vec2(0.);
  return min(vec2(ceil(3. * sqrt(lam))), ceil(sqrt(tau * vec2(a, c))));
}

// Whether the ellipse d^T Q d <= tau around m (Q = conic (A, B, C), d in
// pixels) holds a pixel centre of the rectangle of centres [first, last],
// i.e. whether the splat can blend there. Q is positive definite, so unless m
// is inside the rectangle the minimum of the form lies on an edge, at the
// clamped stationary point of that edge.
bool rect_hits(vec2 m, vec3 Q, float tau, vec2 first, vec2 last) {
  vec2 lo = first - m, hi = last - m;
  if (all(lessThanEqual(lo, vec2(0.))) && all(greaterThanEqual(hi, vec2(0.)))) return true;
  float best = 3.4e38;
  for (int e = 0; e < 2; ++e) {
    float x = e == 0 ? lo.x : hi.x, y = clamp(-Q.y * x / Q.z, lo.y, hi.y);
    best = min(best, Q.x * x * x + 2. * Q.y * x * y + Q.z * y * y);
    y = e == 0 ? lo.y : hi.y;
    x = clamp(-Q.y * y / Q.x, lo.x, hi.x);
    best = min(best, Q.x * x * x + 2. * Q.y * x * y + Q.z * y * y);
  }
  return best <= tau + PX_SPLAT_TAU_MARGIN;
}
bool tile_hits(vec2 m, vec3 Q, float tau, ivec2 t) {
  vec2 first = vec2(t) * float(PX_SPLAT_TILE) + 0.5;
  return rect_hits(m, Q, tau, first, first + float(PX_SPLAT_TILE - 1));
}

// The depth part of a sort key (PX_SPLAT_DEPTH_SPAN).
uint splat_depth_key(float z, uint bits) {
  uint d = floatBitsToUint(max(z, float(PX_SPLAT_NEAR))) - floatBitsToUint(float(PX_SPLAT_NEAR));
  return min(d >> (PX_SPLAT_DEPTH_SPAN - bits), (1u << bits) - 1u);
}

// Tiles [lo, hi) covered by a splat at pixel position m with half extents r.
void tile_rect(in SplatFrame F, vec2 m, vec2 r, out ivec2 lo, out ivec2 hi) {
  ivec2 tiles = ivec2(F.tiles_x, F.tiles_y);
  lo = clamp(ivec2(floor((m - r) / float(PX_SPLAT_TILE))), ivec2(0), tiles);
  hi = clamp(ivec2(ceil((m + r) / float(PX_SPLAT_TILE))), ivec2(0), tiles);
  hi = max(hi, lo);
}
