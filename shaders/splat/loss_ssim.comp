#version 460
// D-SSIM loss gradient, pass chosen by spec constant (see SplatSsimPush in
// splat_interface.h). With S = SSIM(mu_x, mu_y, s_xx, s_xy) per pixel and
// channel, dL/dx = G*(A) + 2 x G*(B) + y G*(C), where B = dS/ds_xx,
// C = dS/ds_xy, A = dS/dmu_x - 2 mu_x B - mu_y C (G* = the Gaussian blur,
// symmetric, zero padding), all scaled by -weight / (3 P).
// Every pass gives each thread a run of RUN pixels along its blur axis and
// slides the 11-tap window over RUN + 10 values held in registers: each
// input word is loaded about 1.6 times instead of 11, and loads are what
// costs on lavapipe. Pass 1 keeps its run's 15 moments in registers and
// computes the SSIM map and partials there, so the moments never reach
// memory.
// BIND (spec constant) reads and writes the six arrays through storage-buffer
// bindings instead of device addresses: on some lavapipe hosts a binding word
// costs a third (gpu/probe.h); the host binds them either way.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common/px.glsl"
#include "splat/splat_interface.h"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatSsimPush pc; };
layout(constant_id = PX_SPEC_SSIM_PASS) const uint PASS = 0;
layout(constant_id = PX_SPEC_SSIM_BIND) const uint BIND = 0;
layout(set = 0, binding = 0, std430) buffer Pred { float pred_b[]; };
layout(set = 0, binding = 1, std430) buffer Tgt { float tgt_b[]; };
layout(set = 0, binding = 2, std430) buffer Tmp { float tmp_b[]; };
layout(set = 0, binding = 3, std430) buffer Mom { float mom_b[]; };
layout(set = 0, binding = 4, std430) buffer Grad { float grad_b[]; };
layout(set = 0, binding = 5, std430) buffer Parts { float parts_b[]; };
// One accessor per array and direction; BIND folds at pipeline creation.
float ld_pred(uint i) { return BIND != 0u ? pred_b[i] : PxF32(pc.pred).v[i]; }
float ld_tgt(uint i) { return BIND != 0u ? tgt_b[i] : PxF32(pc.target).v[i]; }
float ld_tmp(uint i) { return BIND != 0u ? tmp_b[i] : PxF32(pc.tmp).v[i]; }
float ld_mom(uint i) { return BIND != 0u ? mom_b[i] : PxF32(pc.mom).v[i]; }
float ld_grad(uint i) { return BIND != 0u ? grad_b[i] : PxF32(pc.grad).v[i]; }
void st_tmp(uint i, float v) { if (BIND != 0u) tmp_b[i] = v; else PxF32(pc.tmp).v[i] = v; }
void st_mom(uint i, float v) { if (BIND != 0u) mom_b[i] = v; else PxF32(pc.mom).v[i] = v; }
void st_grad(uint i, float v) { if (BIND != 0u) grad_b[i] = v; else PxF32(pc.grad).v[i] = v; }
void st_parts(uint i, float v) { if (BIND != 0u) parts_b[i] = v; else PxF32(pc.parts).v[i] = v; }

const float GW[11] = float[11](0.0010283801, 0.0075987581, 0.0360007721, 0.1093606895, 0.2130055377, 0.2660117249,
                               0.2130055377, 0.1093606895, 0.0360007721, 0.0075987581, 0.0010283801);
const int R = 5;
const int RUN = PX_SPLAT_SSIM_RUN;
const int SPAN = RUN + 2 * R;

// SSIM map and its partials A, B, C at pixel p from its moments mo (mu_x,
// mu_y, E x^2, E y^2, E xy per channel) -> mom [P][9] (stride 15), parts [P].
void pointwise(uint p, float mo[15]) {
  const float C1 = 0.0001, C2 = 0.0009;
  float scale = -pc.weight / (3. * float(pc.width * pc.height));
  float ssum = 0.;
  [[unroll]] for (uint c = 0; c < 3; ++c) {
    float mx = mo[5 * c], my = mo[5 * c + 1];
    float sxx = mo[5 * c + 2] - mx * mx, syy = mo[5 * c + 3] - my * my;
    float sxy = mo[5 * c + 4] - mx * my;
    float N1 = 2. * mx * my + C1, N2 = 2. * sxy + C2, D1 = mx * mx + my * my + C1, D2 = sxx + syy + C2;
    float S = N1 * N2 / (D1 * D2);
    ssum += S;
    float dmx = 2. * my * N2 / (D1 * D2) - S * 2. * mx / D1;
    float B = -S / D2;
    float Cc = 2. * N1 / (D1 * D2);
    float A = dmx - 2. * mx * B - my * Cc;
    st_mom(15 * p + 3 * c, scale * A);
    st_mom(15 * p + 3 * c + 1, scale * B);
    st_mom(15 * p + 3 * c + 2, scale * Cc);
  }
  st_parts(p, ssum);
}

void main() {
  uint W = pc.width, H = pc.height;
  uint id = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  // Horizontal passes (0, 2) walk rows, vertical ones (1, 3) columns;
  // neighbouring threads take neighbouring lines of the vertical passes.
  const bool vert = PASS == 1u || PASS == 3u;
  uint len = vert ? H : W, lines = vert ? W : H;
  uint segs = (len + RUN - 1) / RUN;
  if (id >= lines * segs) return;
  uint line = vert ? id % lines : id / segs, seg = vert ? id / lines : id % segs;
  int s0 = int(seg) * RUN - R;  // axis position of window slot 0
  uint q[SPAN];                  // pixel of each slot
  bool in_[SPAN];
  float wt[SPAN];                // 1 inside the image, 0 for the zero padding
  [[unroll]] for (int i = 0; i < SPAN; ++i) {
    int pos = s0 + i;
    in_[i] = pos >= 0 && pos < int(len);
    wt[i] = in_[i] ? 1. : 0.;
    uint pc_ = uint(clamp(pos, 0, int(len) - 1));  // loads stay unconditional: masked loads cost more
    q[i] = vert ? pc_ * W + line : line * W + pc_;
  }
  if (PASS == 0u) {
    [[unroll]] for (uint c = 0; c < 3; ++c) {
      float a[SPAN], b[SPAN];
      [[unroll]] for (int i = 0; i < SPAN; ++i) {
        a[i] = wt[i] * ld_pred(4 * q[i] + c);
        b[i] = wt[i] * ld_tgt(4 * q[i] + c);
      }
      [[unroll]] for (int o = 0; o < RUN; ++o) {
        float m[5] = float[5](0., 0., 0., 0., 0.);
        [[unroll]] for (int t = 0; t <= 2 * R; ++t) {
          float x = a[o + t], y = b[o + t], g = GW[t];
          m[0] += g * x;
          m[1] += g * y;
          m[2] += g * x * x;
          m[3] += g * y * y;
          m[4] += g * x * y;
        }
        if (in_[o + R])
          [[unroll]] for (uint k = 0; k < 5; ++k) st_tmp(15 * q[o + R] + 5 * c + k, m[k]);
      }
    }
  } else if (PASS == 1u) {
    float mo[RUN][15];
    [[unroll]] for (uint k = 0; k < 15; ++k) {
      float v[SPAN];
      [[unroll]] for (int i = 0; i < SPAN; ++i) v[i] = wt[i] * ld_tmp(15 * q[i] + k);
      [[unroll]] for (int o = 0; o < RUN; ++o) {
        float acc = 0.;
        [[unroll]] for (int t = 0; t <= 2 * R; ++t) acc += GW[t] * v[o + t];
        mo[o][k] = acc;
      }
    }
    [[unroll]] for (int o = 0; o < RUN; ++o)
      if (in_[o + R]) pointwise(q[o + R], mo[o]);
  } else if (PASS == 2u) {
    [[unroll]] for (uint k = 0; k < 9; ++k) {
      float v[SPAN];
      [[unroll]] for (int i = 0; i < SPAN; ++i) v[i] = wt[i] * ld_mom(15 * q[i] + k);
      [[unroll]] for (int o = 0; o < RUN; ++o) {
        float acc = 0.;
        [[unroll]] for (int t = 0; t <= 2 * R; ++t) acc += GW[t] * v[o + t];
        if (in_[o + R]) st_tmp(15 * q[o + R] + k, acc);
      }
    }
  } else {
    [[unroll]] for (uint c = 0; c < 3; ++c) {
      float acc[RUN][3];
      [[unroll]] for (uint k = 0; k < 3; ++k) {
        float v[SPAN];
        [[unroll]] for (int i = 0; i < SPAN; ++i) v[i] = wt[i] * ld_tmp(15 * q[i] + 3 * c + k);
        [[unroll]] for (int o = 0; o < RUN; ++o) {
          float s = 0.;
          [[unroll]] for (int t = 0; t <= 2 * R; ++t) s += GW[t] * v[o + t];
          acc[o][k] = s;
        }
      }
      [[unroll]] for (int o = 0; o < RUN; ++o) {
        if (!in_[o + R]) continue;
        uint p = q[o + R];
        float a = ld_pred(4 * p + c), b = ld_tgt(4 * p + c);
        st_grad(4 * p + c, ld_grad(4 * p + c) + acc[o][0] + 2. * a * acc[o][1] + b * acc[o][2]);
      }
    }
  }
}
