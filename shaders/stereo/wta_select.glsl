// Winner-takes-all of one pixel, shared by stereo/wta and the fused last
// sweep of stereo/sgm_lines. Callers feed every cost twice, in unrolled
// loops over k (static indices): wta_best() for all k, then wta_second();
// wta_write() then writes the outputs:
//  - left disparity with parabolic subpixel refinement and the uniqueness
//    test (as OpenCV: invalid when some S(d), |d - best| > 1, has
//    S(d) * (100 - ratio) < S(best) * 100); NaN where invalid;
//  - a confidence (S2 - S1) / S2, S2 the best cost outside best+-1;
//  - the right view's winner as OpenCV's SGBM finds it: each left pixel x
//    with best index k offers (S1, k) to right pixel x - min_disp - k and the
//    smallest offer wins (atomicMin on S1 << 10 | k; disp_r is cleared to
//    0xffffffff first). The left-right check runs after, on the host.
struct Wta {
  uint best, bi, second, a, b;
};

Wta wta_init() { return Wta(0xffffffffu, 0u, 0xffffffffu, 0u, 0u); }

void wta_best(inout Wta w, uint k, uint v, uint D) {
  bool take = k < D && v < w.best;  // strict: ties keep the smallest d
  w.best = take ? v : w.best;
  w.bi = take ? k : w.bi;
}

void wta_second(inout Wta w, uint k, uint v, uint D) {
  if (k < D && (k + 1u < w.bi || k > w.bi + 1u)) w.second = min(w.second, v);
  w.a = k + 1u == w.bi ? v : w.a;
  w.b = k == w.bi + 1u ? v : w.b;
}

void wta_write(Wta w, uint pix, uint width, uint D, int min_disp, uint uniqueness, uint subpixel, uvec2 disp,
               uvec2 conf, uvec2 disp_r) {
  float d = float(int(w.bi) + min_disp);
  if (subpixel != 0u && w.bi > 0u && w.bi + 1u < D) {
    int denom = int(w.a) + int(w.b) - 2 * int(w.best);
    if (denom > 0) d += float(int(w.a) - int(w.b)) / float(2 * denom);
  }
  const uint BIG = 0xffffffffu;
  bool unique = uniqueness == 0u || w.second == BIG || w.second * (100u - uniqueness) >= w.best * 100u;
  PxF32(disp).v[pix] = unique ? d : uintBitsToFloat(0x7fc00000u);
  PxF32(conf).v[pix] =
      w.second == BIG ? 1.0 : (w.second == 0u ? 0.0 : float(w.second - w.best) / float(w.second));
  int x = int(pix % width), xr = x - min_disp - int(w.bi);
  if (xr >= 0 && xr < int(width)) atomicMin(PxU32(disp_r).v[pix - uint(x) + uint(xr)], (w.best << 10) | w.bi);
}
