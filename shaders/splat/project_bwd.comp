#version 460
// Backward of project_fwd, one thread per Gaussian: from the 2D gradients
// (mean2d, conic, opacity, rgb) to every parameter, recomputing the forward.
// Also accumulates the densification statistic |dL/d mean2d| in NDC units,
// and adds the MCMC regularisers' gradients (SplatBwdPush).
//   in : params, proj, counts, offsets, g2d [N][9] (atomic mode) or
//        g2d_isect [M][9] (deterministic mode, summed in slot order)
//   out: grads (the params layout, overwritten), or with ADAM the params and
//        moments m, v stepped in place; densify [N][2] (accumulated)
// BIND (spec constant) reaches these arrays through bindings 0-7 instead of
// device addresses (cheaper on some lavapipe hosts, gpu/probe.h); the host
// binds them either way.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "splat/splat_interface.h"
#include "splat/splat_common.glsl"
#include "learn/adam.glsl"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatBwdPush pc; };

// K (coefficients stored per Gaussian) and the gradient mode are spec
// constants: lavapipe predicates branches rather than taking them, so runtime
// switches would pay for both sides, and a runtime K would keep the
// coefficients out of registers.
layout(constant_id = PX_SPEC_SPLAT_K) const uint K = 16;
layout(constant_id = PX_SPEC_SPLAT_DET) const uint DET = 0;
layout(constant_id = PX_SPEC_SPLAT_ADAM) const uint ADAM = 0;
layout(constant_id = PX_SPEC_SPLAT_KA) const uint KA = 16;
layout(constant_id = PX_SPEC_SPLAT_BIND) const uint BIND = 0;
layout(set = 0, binding = 0, std430) buffer Params { float par_b[]; };
layout(set = 0, binding = 1, std430) buffer Mom1 { float m_b[]; };
layout(set = 0, binding = 2, std430) buffer Mom2 { float v_b[]; };
layout(set = 0, binding = 3, std430) buffer Grads { float grad_b[]; };
layout(set = 0, binding = 4, std430) buffer G2d { float g2d_b[]; };  // g2d, or g2d_isect when DET
layout(set = 0, binding = 5, std430) buffer Counts { uint cnt_b[]; };
layout(set = 0, binding = 6, std430) buffer Offsets { uint off_b[]; };
layout(set = 0, binding = 7, std430) buffer Dens { float dens_b[]; };

// Accessors by flat index (params and grads: the params layout); BIND folds
// at pipeline creation. F is the frame, read once in main.
SplatFrame F;
float ld_par(uint i) { return BIND != 0u ? par_b[i] : PxF32(F.means).v[i]; }
float ld_m(uint i) { return BIND != 0u ? m_b[i] : PxF32(pc.m).v[i]; }
float ld_v(uint i) { return BIND != 0u ? v_b[i] : PxF32(pc.v).v[i]; }
float ld_g2d(uint i) { return BIND != 0u ? g2d_b[i] : PxF32(DET != 0u ? F.g2d_isect : F.g2d).v[i]; }
uint ld_cnt(uint i) { return BIND != 0u ? cnt_b[i] : PxU32(F.counts).v[i]; }
uint ld_off(uint i) { return BIND != 0u ? off_b[i] : PxU32(F.offsets).v[i]; }
float ld_dens(uint i) { return BIND != 0u ? dens_b[i] : PxF32(F.densify).v[i]; }
void st_par(uint i, float x) { if (BIND != 0u) par_b[i] = x; else PxF32(F.means).v[i] = x; }
void st_m(uint i, float x) { if (BIND != 0u) m_b[i] = x; else PxF32(pc.m).v[i] = x; }
void st_v(uint i, float x) { if (BIND != 0u) v_b[i] = x; else PxF32(pc.v).v[i] = x; }
void st_grad(uint i, float x) { if (BIND != 0u) grad_b[i] = x; else PxF32(F.grads).v[i] = x; }
void st_dens(uint i, float x) { if (BIND != 0u) dens_b[i] = x; else PxF32(F.densify).v[i] = x; }
vec3 par3(uint i) { return vec3(ld_par(i), ld_par(i + 1u), ld_par(i + 2u)); }

// Parameter i of the flat layout, value p, gradient d: the gradient goes to
// memory, or (ADAM) the parameter takes its step with rate lr.
void put(uint i, float p, float d, float lr) {
  if (ADAM == 0u) {
    st_grad(i, d);
  } else {
    float m = ld_m(i), v = ld_v(i);
    st_par(i, adam_update(p, d, m, v, lr, pc.beta1, pc.beta2, pc.eps, pc.bias1, pc.bias2));
    st_m(i, m);
    st_v(i, v);
  }
}

void main() {
  uint g = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  if (g >= pc.n) return;
  F = PxSplatFrame(pc.frame).f;
  const uint nN = pc.n;
  uint cnt = ld_cnt(g);
  // A culled Gaussian (cnt = 0) runs the same code and stores zeros: on
  // lavapipe an early-out branch would cost as much as the work it skips.
  bool vis = cnt > 0u;
  float d2[PX_SPLAT_G2D];
  if (DET != 0u) {
    uint o = ld_off(g) - cnt;
    for (int k = 0; k < PX_SPLAT_G2D; ++k) d2[k] = 0.;
    for (uint s = 0; s < cnt; ++s)
      for (int k = 0; k < PX_SPLAT_G2D; ++k) d2[k] += ld_g2d((o + s) * PX_SPLAT_G2D + k);
  } else {
    for (int k = 0; k < PX_SPLAT_G2D; ++k) d2[k] = vis ? ld_g2d(g * PX_SPLAT_G2D + k) : 0.;
  }
  vec2 dm = vec2(d2[0], d2[1]);
  float dA = d2[2], dB = d2[3], dC = d2[4], dop = d2[5];
  vec3 dcol = vec3(d2[6], d2[7], d2[8]);

  // Forward, again.
  vec3 p = par3(3u * g);
  mat3 W = cam_rot(F);
  vec3 t = W * p + vec3(F.trans[0], F.trans[1], F.trans[2]);
  vec3 ls = par3(3u * nN + 3u * g);
  vec3 s = exp(ls);
  vec4 q = vec4(par3(6u * nN + 4u * g), ld_par(6u * nN + 4u * g + 3u));
  float qn = length(q);
  vec4 qh = q / qn;
  mat3 R = quat_rot(qh);
  mat3 M = R * mat3(s.x, 0., 0., 0., s.y, 0., 0., 0., s.z);
  mat3 S3 = M * transpose(M);
  float iz = 1. / t.z, iz2 = iz * iz;
  float rx = t.x * iz, ry = t.y * iz;
  bool clx = rx < -F.lim_x || rx > F.lim_x, cly = ry < -F.lim_y || ry > F.lim_y;
  float tx = clamp(rx, -F.lim_x, F.lim_x) * t.z;
  float ty = clamp(ry, -F.lim_y, F.lim_y) * t.z;
  mat3 J = transpose(mat3(F.fx * iz, 0., -F.fx * tx * iz2, 0., F.fy * iz, -F.fy * ty * iz2, 0., 0., 0.));
  mat3 T = J * W;
  mat3 S2 = T * S3 * transpose(T);
  float a = S2[0][0], b = S2[1][0], c = S2[1][1];
  float det0 = a * c - b * b;
  float a2 = a + PX_SPLAT_LOWPASS, c2 = c + PX_SPLAT_LOWPASS;
  float det = a2 * c2 - b * b;
  bool aa = (F.flags & PX_SPLAT_ANTIALIASED) != 0u;
  float ratio = det0 / det;
  float comp = aa ? sqrt(max(ratio, 0.)) : 1.;

  // Colour -> SH and view direction.
  vec3 campos = vec3(F.campos[0], F.campos[1], F.campos[2]);
  vec3 dv = p - campos;
  float dl = length(dv);
  vec3 dir = dv / dl;
  float bs[16];
  vec3 bg16[16];
  sh_basis(dir, F.sh_degree, bs);  // zero past the active degree
  sh_basis_grad(dir, F.sh_degree, bg16);
  // Only the active coefficients matter (bs, bg16 are zero past them).
  vec3 coef[KA];
  vec3 col = vec3(0.5);
  const uint sh0 = 11u * nN;
  [[unroll]] for (uint k = 0; k < KA; ++k) {
    coef[k] = par3(sh0 + 3u * (g * K + k));
    col += bs[k] * coef[k];
  }
  vec3 dc = vec3(col.x > 0. ? dcol.x : 0., col.y > 0. ? dcol.y : 0., col.z > 0. ? dcol.z : 0.);
  vec3 ddir = vec3(0.);
  [[unroll]] for (uint k = 0; k < KA; ++k) {
    vec3 d = vis ? bs[k] * dc : vec3(0.);
    float lr = k == 0u ? pc.lr_dc : pc.lr_rest;
    for (uint c = 0; c < 3u; ++c) put(sh0 + 3u * (g * K + k) + c, coef[k][c], d[c], lr);
    ddir += dot(coef[k], dc) * bg16[k];
  }
  if (ADAM == 0u)  // inactive coefficients: zero gradients
    [[unroll]] for (uint k = KA; k < K; ++k)
      for (uint c = 0; c < 3u; ++c) st_grad(sh0 + 3u * (g * K + k) + c, 0.);
  vec3 dp = (ddir - dir * dot(dir, ddir)) / dl;

  // Opacity.
  float lo = ld_par(10u * nN + g);
  float sig = 1. / (1. + exp(-lo));
  put(10u * nN + g, lo, (vis ? dop * comp : 0.) * sig * (1. - sig) + pc.opacity_reg * sig * (1. - sig),
      pc.lr_opacities);
  float dcomp = dop * sig;

  // Conic -> 2D covariance (with the low-pass), plus the compensation term.
  mat2 Q = mat2(c2 / det, -b / det, -b / det, a2 / det);
  mat2 GQ = mat2(dA, 0.5 * dB, 0.5 * dB, dC);
  mat2 GS = -(Q * GQ * Q);
  float da = GS[0][0], dcc = GS[1][1], db = GS[0][1] + GS[1][0];
  if (aa && ratio > 0. && comp > 0.) {
    float h = 0.5 / comp / (det * det);
    da += dcomp * h * (c * det - det0 * c2);
    dcc += dcomp * h * (a * det - det0 * a2);
    db += dcomp * h * (-2. * b * (det - det0));
  }
  mat3 G = mat3(da, 0.5 * db, 0., 0.5 * db, dcc, 0., 0., 0., 0.);
  mat3 dT = 2. * G * T * S3;
  mat3 dS3 = transpose(T) * G * T;
  mat3 dJ = dT * transpose(W);
  float dJ00 = dJ[0][0], dJ02 = dJ[2][0], dJ11 = dJ[1][1], dJ12 = dJ[2][1];
  vec3 dt = vec3(0.);
  float dtx = dJ02 * (-F.fx * iz2), dty = dJ12 * (-F.fy * iz2);
  dt.z += dJ00 * (-F.fx * iz2) + dJ02 * (2. * F.fx * tx * iz2 * iz) + dJ11 * (-F.fy * iz2) +
          dJ12 * (2. * F.fy * ty * iz2 * iz);
  if (clx) dt.z += dtx * tx * iz; else dt.x += dtx;
  if (cly) dt.z += dty * ty * iz; else dt.y += dty;
  dt.x += dm.x * F.fx * iz;
  dt.y += dm.y * F.fy * iz;
  dt.z += -(dm.x * F.fx * t.x + dm.y * F.fy * t.y) * iz2;
  dp += transpose(W) * dt;
  for (uint a = 0; a < 3u; ++a) put(3u * g + a, p[a], vis ? dp[a] : 0., pc.lr_means);

  // 3D covariance -> scale and rotation.
  mat3 dM = 2. * dS3 * M;
  vec3 dsv = vec3(dot(dM[0], R[0]), dot(dM[1], R[1]), dot(dM[2], R[2]));
  vec3 dls = (vis ? dsv * s : vec3(0.)) + pc.scale_reg * s;
  for (uint a = 0; a < 3u; ++a) put(3u * nN + 3u * g + a, ls[a], dls[a], pc.lr_scales);
  mat3 dR = mat3(dM[0] * s.x, dM[1] * s.y, dM[2] * s.z);
  // G_rc = dR[c][r]
  float G00 = dR[0][0], G01 = dR[1][0], G02 = dR[2][0];
  float G10 = dR[0][1], G11 = dR[1][1], G12 = dR[2][1];
  float G20 = dR[0][2], G21 = dR[1][2], G22 = dR[2][2];
  float w = qh.x, x = qh.y, y = qh.z, z = qh.w;
  vec4 dqh;
  dqh.x = 2. * (-z * G01 + y * G02 + z * G10 - x * G12 - y * G20 + x * G21);
  dqh.y = 2. * (y * G01 + z * G02 + y * G10 - 2. * x * G11 - w * G12 + z * G20 + w * G21 - 2. * x * G22);
  dqh.z = 2. * (-2. * y * G00 + x * G01 + w * G02 + x * G10 + z * G12 - w * G20 + z * G21 - 2. * y * G22);
  dqh.w = 2. * (-2. * z * G00 - w * G01 + x * G02 + w * G10 - 2. * z * G11 + y * G12 + x * G20 + y * G21);
  vec4 dq = (dqh - qh * dot(qh, dqh)) / qn;
  for (uint k = 0; k < 4u; ++k) put(6u * nN + 4u * g + k, q[k], vis ? dq[k] : 0., pc.lr_quats);

  st_dens(2u * g, ld_dens(2u * g) + (vis ? length(dm * vec2(0.5 * float(F.width), 0.5 * float(F.height))) : 0.));
  st_dens(2u * g + 1u, ld_dens(2u * g + 1u) + (vis ? 1. : 0.));
}
