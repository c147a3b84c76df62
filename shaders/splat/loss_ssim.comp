#version 460
// D-SSIM loss gradient, one thread per pixel, pass chosen by the push (see
// SplatSsimPush in splat_interface.h). With S = SSIM(mu_x, mu_y, s_xx, s_xy)
// per pixel and channel, dL/dx = G*(A) + 2 x G*(B) + y G*(C), where
// B = dS/ds_xx, C = dS/ds_xy, A = dS/dmu_x - 2 mu_x B - mu_y C (G* = the
// Gaussian blur, symmetric, zero padding), all scaled by -weight / (3 P).
#extension GL_GOOGLE_include_directive : require
#include "common/px.glsl"
#include "splat/splat_interface.h"

layout(local_size_x = PX_SPLAT_WG) in;
layout(push_constant) uniform Push { SplatSsimPush pc; };

const float GW[11] = float[11](0.0010283801, 0.0075987581, 0.0360007721, 0.1093606895, 0.2130055377, 0.2660117249,
                               0.2130055377, 0.1093606895, 0.0360007721, 0.0075987581, 0.0010283801);

void main() {
  uint p = px_group_index() * PX_SPLAT_WG + gl_LocalInvocationID.x;
  uint W = pc.width, H = pc.height;
  if (p >= W * H) return;
  int x = int(p % W), y = int(p / W);
  PxF32 pred = PxF32(pc.pred), tgt = PxF32(pc.target), tmp = PxF32(pc.tmp), mom = PxF32(pc.mom);
  if (pc.pass == 0u) {
    float acc[15];
    for (int k = 0; k < 15; ++k) acc[k] = 0.;
    for (int t = -5; t <= 5; ++t) {
      int xx = x + t;
      if (xx < 0 || xx >= int(W)) continue;
      uint q = uint(y) * W + uint(xx);
      for (int c = 0; c < 3; ++c) {
        float a = pred.v[4 * q + c], b = tgt.v[4 * q + c], g = GW[t + 5];
        acc[5 * c] += g * a;
        acc[5 * c + 1] += g * b;
        acc[5 * c + 2] += g * a * a;
        acc[5 * c + 3] += g * b * b;
        acc[5 * c + 4] += g * a * b;
      }
    }
    for (int k = 0; k < 15; ++k) tmp.v[15 * p + k] = acc[k];
  } else if (pc.pass == 1u || pc.pass == 3u) {
    bool vert = pc.pass == 1u;
    uint n = vert ? 15u : 9u;
    float acc[15];
    for (int k = 0; k < 15; ++k) acc[k] = 0.;
    for (int t = -5; t <= 5; ++t) {
      int xx = vert ? x : x + t, yy = vert ? y + t : y;
      if (xx < 0 || xx >= int(W) || yy < 0 || yy >= int(H)) continue;
      uint q = uint(yy) * W + uint(xx);
      for (uint k = 0; k < n; ++k) acc[k] += GW[t + 5] * tmp.v[15 * q + k];
    }
    for (uint k = 0; k < n; ++k) mom.v[15 * p + k] = acc[k];
  } else if (pc.pass == 2u) {
    const float C1 = 0.0001, C2 = 0.0009;
    float scale = -pc.weight / (3. * float(W * H));
    float ssum = 0.;
    for (int c = 0; c < 3; ++c) {
      float mx = mom.v[15 * p + 5 * c], my = mom.v[15 * p + 5 * c + 1];
      float sxx = mom.v[15 * p + 5 * c + 2] - mx * mx, syy = mom.v[15 * p + 5 * c + 3] - my * my;
      float sxy = mom.v[15 * p + 5 * c + 4] - mx * my;
      float N1 = 2. * mx * my + C1, N2 = 2. * sxy + C2, D1 = mx * mx + my * my + C1, D2 = sxx + syy + C2;
      float S = N1 * N2 / (D1 * D2);
      ssum += S;
      float dmx = 2. * my * N2 / (D1 * D2) - S * 2. * mx / D1;
      float B = -S / D2;
      float Cc = 2. * N1 / (D1 * D2);
      float A = dmx - 2. * mx * B - my * Cc;
      tmp.v[15 * p + 3 * c] = scale * A;
      tmp.v[15 * p + 3 * c + 1] = scale * B;
      tmp.v[15 * p + 3 * c + 2] = scale * Cc;
    }
    PxF32(pc.parts).v[p] = ssum;
  } else {
    float acc[9];
    for (int k = 0; k < 9; ++k) acc[k] = 0.;
    for (int t = -5; t <= 5; ++t) {
      int yy = y + t;
      if (yy < 0 || yy >= int(H)) continue;
      uint q = uint(yy) * W + uint(x);
      for (int k = 0; k < 9; ++k) acc[k] += GW[t + 5] * mom.v[15 * q + k];
    }
    PxF32 grad = PxF32(pc.grad);
    for (int c = 0; c < 3; ++c) {
      float a = pred.v[4 * p + c], b = tgt.v[4 * p + c];
      grad.v[4 * p + c] += acc[3 * c] + 2. * a * acc[3 * c + 1] + b * acc[3 * c + 2];
    }
  }
}
