#version 460
// Dominant orientations (VLFeat's): a 36-bin histogram of gradient angles in
// a circular window of radius 3 * 1.5 sigma, Gaussian-weighted (1.5 sigma),
// each sample split linearly between its two nearest bins; the histogram is
// smoothed 6 times by a circular box of 3; peaks above 0.8 of the maximum,
// refined by a parabola. The `max_ori` strongest are kept, strongest first
// (COLMAP keeps the first ones in bin order instead). One workgroup (one
// subgroup) per keypoint; lanes take the window's rows in turn.
#extension GL_GOOGLE_include_directive : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#include "common/px.glsl"
#include "sfm/sfm_interface.h"
#include "sfm/sift_common.glsl"

layout(local_size_x_id = PX_SPEC_SIFT_SG) in;
layout(push_constant) uniform Push { SiftOrientPush pc; };

const int NB = 36;

void main() {
  uint i = px_group_index();
  if (i >= pc.n) return;
  SiftKeypoint k = SiftKps(pc.kps).v[i];
  vec4 out_ori = vec4(-1.0);
  if (k.valid != 0u) {
    PxF32 g = PxF32(pc.gauss);
    int w = int(pc.width), h = int(pc.height), si = int(k.level);
    int xi = int(k.x + 0.5), yi = int(k.y + 0.5);
    float sigmaw = 1.5 * k.sigma;
    int W = max(int(floor(3.0 * sigmaw)), 1);
    float hist[NB];
    for (int b = 0; b < NB; ++b) hist[b] = 0.0;
    const int lanes = int(gl_WorkGroupSize.x);
    for (int ys = max(-W, -yi) + int(gl_LocalInvocationID.x); ys <= min(W, h - 1 - yi); ys += lanes)
      for (int xs = max(-W, -xi); xs <= min(W, w - 1 - xi); ++xs) {
        float dx = float(xi + xs) - k.x, dy = float(yi + ys) - k.y, r2 = dx * dx + dy * dy;
        if (r2 >= float(W * W) + 0.6) continue;
        float wgt = exp(-r2 / (2.0 * sigmaw * sigmaw));
        vec2 ma = sift_gradient(g, si, xi + xs, yi + ys, w, h);
        float fbin = float(NB) * ma.y / SIFT_2PI;
        int bin = int(floor(fbin - 0.5));
        float rbin = fbin - float(bin) - 0.5;
        hist[(bin + NB) % NB] += (1.0 - rbin) * ma.x * wgt;
        hist[(bin + 1) % NB] += rbin * ma.x * wgt;
      }
    for (int b = 0; b < NB; ++b) hist[b] = subgroupAdd(hist[b]);
    // VLFeat smooths in place with a running `prev`; lavapipe (Mesa 22.3) gave
    // wrong sums for that loop, so from a copy (the same sums, same order).
    for (int it = 0; it < 6; ++it) {
      float src[NB] = hist;
      for (int b = 0; b < NB; ++b) hist[b] = (src[(b + NB - 1) % NB] + src[b] + src[(b + 1) % NB]) / 3.0;
    }
    float maxh = 0.0;
    for (int b = 0; b < NB; ++b) maxh = max(maxh, hist[b]);
    // Peaks, kept in order of height (ties: the lower bin).
    float peak[PX_SIFT_MAX_ORI];
    for (int j = 0; j < PX_SIFT_MAX_ORI; ++j) peak[j] = -1.0;
    for (int b = 0; b < NB; ++b) {
      float h0 = hist[b], hm = hist[(b + NB - 1) % NB], hp = hist[(b + 1) % NB];
      if (!(h0 > 0.8 * maxh && h0 > hm && h0 > hp)) continue;
      float di = -0.5 * (hp - hm) / (hp + hm - 2.0 * h0);
      float th = SIFT_2PI * (float(b) + di + 0.5) / float(NB);
      if (th >= SIFT_2PI) th -= SIFT_2PI;
      if (th < 0.0) th += SIFT_2PI;
      for (int j = 0; j < int(pc.max_ori); ++j) {
        if (h0 <= peak[j]) continue;
        for (int m = int(pc.max_ori) - 1; m > j; --m) peak[m] = peak[m - 1], out_ori[m] = out_ori[m - 1];
        peak[j] = h0, out_ori[j] = th;
        break;
      }
    }
  }
  if (gl_LocalInvocationID.x == 0u) PxVec4(pc.ori).v[i] = out_ori;
}
