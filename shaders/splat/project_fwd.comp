#version 460
// Projection, one thread per Gaussian: frustum cull, EWA 2D covariance with
// the 0.3 low-pass (and Mip-Splatting opacity compensation when
// antialiased), SH colour for this view, tiles touched.
//   in : means [N][3], scales [N][3], quats [N][4], opacities [N], sh [N][K][3]
//   out: proj [N] ProjectedSplat (all zero when culled)
//        counts [N] tiles touched (those tile_hits, for rectangles up to
//        PX_SPLAT_EXACT_TILES), 0 when culled
// BIND (spec constant): params, proj and counts through bindings 0-2 instead
// of device addresses (cheaper on some lavapipe hosts, gpu/probe.h).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatPush pc; };
layout(constant_id = PX_SPEC_SPLAT_BIND) const uint BIND = 0;
layout(set = 0, binding = 0, std430) buffer Params { float par_b[]; };
layout(set = 0, binding = 1, std430) buffer Proj { ProjectedSplat proj_b[]; };
layout(set = 0, binding = 2, std430) buffer Counts { uint cnt_b[]; };

// Accessors (params by flat index, the params layout); BIND folds at
// pipeline creation. F is the frame, read once in main.
SplatFrame F;
float ld_par(uint i) { return BIND != 0u ? par_b[i] : PxF32(F.means).v[i]; }
vec3 par3(uint i) { return vec3(ld_par(i), ld_par(i + 1u), ld_par(i + 2u)); }
void st_proj(uint g, ProjectedSplat p) {
  if (BIND != 0u) proj_b[g] = p;
  else splat_store_projected(F.proj, g, p);
}
void st_cnt(uint i, uint x) { if (BIND != 0u) cnt_b[i] = x; else PxU32(F.counts).v[i] = x; }

void main() {
  uint g = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  if (g >= pc.n) return;
  F = PxSplatFrame(pc.frame).f;
  const uint N = pc.n;
  st_proj(g, ProjectedSplat(0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0., 0.));
  st_cnt(g, 0u);

  vec3 p = par3(3u * g);
  mat3 W = cam_rot(F);
  vec3 t = W * p + vec3(F.trans[0], F.trans[1], F.trans[2]);
  if (!(t.z > PX_SPLAT_NEAR)) return;

  vec3 s = exp(par3(3u * N + 3u * g));
  vec4 q = vec4(par3(6u * N + 4u * g), ld_par(6u * N + 4u * g + 3u));
  float qn = length(q);
  if (!(qn > 0.)) return;
  mat3 M = quat_rot(q / qn) * mat3(s.x, 0., 0., 0., s.y, 0., 0., 0., s.z);
  mat3 S3 = M * transpose(M);

  float iz = 1. / t.z;
  float tx = clamp(t.x * iz, -F.lim_x, F.lim_x) * t.z;
  float ty = clamp(t.y * iz, -F.lim_y, F.lim_y) * t.z;
  // J (2x3) as the first two rows of a mat3 (third row zero).
  mat3 J = transpose(mat3(F.fx * iz, 0., -F.fx * tx * iz * iz, 0., F.fy * iz, -F.fy * ty * iz * iz, 0., 0., 0.));
  mat3 T = J * W;
  mat3 S2 = T * S3 * transpose(T);
  float a = S2[0][0], b = S2[1][0], c = S2[1][1];
  float det0 = a * c - b * b;
  a += PX_SPLAT_LOWPASS;
  c += PX_SPLAT_LOWPASS;
  float det = a * c - b * b;
  if (!(det > 0.)) return;
  float comp = (F.flags & PX_SPLAT_ANTIALIASED) != 0u ? sqrt(max(det0 / det, 0.)) : 1.;
  float mid = 0.5 * (a + c);
  float lam = mid + sqrt(max(0.1, mid * mid - det));
  float op = comp / (1. + exp(-ld_par(10u * N + g)));
  vec2 r = splat_extent(op, a, c, lam);
  vec2 m = vec2(F.fx * t.x * iz + F.cx, F.fy * t.y * iz + F.cy);
  ivec2 lo, hi;
  tile_rect(F, m, r, lo, hi);
  uint cnt = uint((hi.x - lo.x) * (hi.y - lo.y));
  if (cnt == 0u) return;
  vec3 Q = vec3(c / det, -b / det, a / det);
  if (cnt <= PX_SPLAT_EXACT_TILES) {  // only the tiles the ellipse reaches (emit_keys applies the same test)
    float tau = splat_tau(op);
    cnt = 0u;
    for (int y = lo.y; y < hi.y; ++y)
      for (int x = lo.x; x < hi.x; ++x) cnt += tile_hits(m, Q, tau, ivec2(x, y)) ? 1u : 0u;
    if (cnt == 0u) return;
  }

  vec3 dir = normalize(p - vec3(F.campos[0], F.campos[1], F.campos[2]));
  float bs[16];
  sh_basis(dir, F.sh_degree, bs);
  vec3 col = vec3(0.5);
  uint K = F.sh_coeffs;
  uint nk = min((F.sh_degree + 1u) * (F.sh_degree + 1u), K);
  for (uint k = 0; k < nk; ++k) col += bs[k] * par3(11u * N + 3u * (g * K + k));
  col = max(col, vec3(0.));

  st_proj(g, ProjectedSplat(m.x, m.y, t.z, op, Q.x, Q.y, Q.z, r.x, col.x, col.y, col.z, r.y));
  st_cnt(g, cnt);
}
