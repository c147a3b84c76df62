// engine/stereo kernels: matching costs, SGM aggregation, winner-takes-all.
// Shared by GLSL and C++. Every buffer is a device address (PX_ADDR): the
// aggregated-cost volume is W*H*Dp*2 bytes and passes 128 MiB quickly
// (1280x720x128 = 225 MiB).
//
// Data layout (all row-major, y then x):
//   image   [H*W*C] one uint per sample (8- or 16-bit values), interleaved
//   gray    [H*W]   uint intensity on an 8-bit scale (16-bit input >> 8)
//   grayp   [H*stride] full-precision gray, padded (see StereoPrepPush)
//   feat    [H*W+2] uvec2: census bits (census costs) or packed BT terms:
//                   .x = I | Imin<<8 | Imax<<16, .y = G | Gmin<<8 | Gmax<<16
//                   (I intensity, G clipped x-Sobel + cap, min/max over the
//                   half-pixel neighbourhood, Birchfield-Tomasi)
//   cost    [(H*W+1)*Dp] uint8 matching cost, four disparities per uint word
//                   (+ a dummy pixel W*H that finished lanes write);
//                   computed once by stereo/cost: on lavapipe every 32-bit
//                   word moved is the cost, so paths read 1/4 word per
//                   disparity instead of the 2-word features of both views
//   sum     [H*W*Dp] uint16 aggregated cost, two disparities per uint word,
//                   disparity index k = d - min_disp, Dp = padded range
//   disp    [H*W]   float WTA disparity (subpixel), NaN where invalid
//   disp_r  [H*W]   uint right-view winner offers, S1 << 10 | k (wta_select.glsl),
//                   all ones for none; the host decodes them for the LR check
//   conf    [H*W]   float confidence in [0,1]
#ifndef PX_STEREO_INTERFACE_H
#define PX_STEREO_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

// Cost kinds (PX_SPEC_STEREO_COST).
#define PX_STEREO_COST_CENSUS 0
#define PX_STEREO_COST_BT 1

// Right-view disparity of a pixel with no candidate (INT_MIN).
#define PX_STEREO_NO_DISP (-2147483647 - 1)

// Workgroup sizes.
#define PX_STEREO_PREP_WG 64
#define PX_STEREO_WTA_WG 64
#define PX_STEREO_COST_WG 64
#define PX_STEREO_COST_RUN 32  // pixels per cost invocation (a run along the row)

// Specialization constant ids.
#define PX_SPEC_STEREO_SG 0    // sgm/bm: local_size_x = subgroup size (workgroup = one subgroup)
#define PX_SPEC_STEREO_KD 1    // sgm: disparities per lane (multiple of 8), Dp = SG * KD; sgm_lines, wta: Dp
#define PX_SPEC_STEREO_COST 2  // PX_STEREO_COST_*
#define PX_SPEC_STEREO_CW 4    // prep: census window width (5, 7, 9)
#define PX_SPEC_STEREO_CH 5    // prep: census window height (5, 7)
#define PX_SPEC_STEREO_VOL8 3  // wta: 1 = read the uint8 cost volume (BM), 0 = uint16 sums
#define PX_SPEC_STEREO_FIRST 6 // sgm: 1 = first dispatch (forward sweep writes sum, no read)
#define PX_SPEC_STEREO_LAST 7  // sgm_lines: 1 = last dispatch (backward sweep ends in the WTA)

// Features in two passes, both images per dispatch (gl_WorkGroupID.z):
// stereo/gray writes the padded full-precision gray `grayp` ([H*stride],
// PX_STEREO_PAD replicated columns each side, stride a multiple of 4) and the
// 8-bit gray; stereo/prep reads grayp and writes `feat`.
#define PX_STEREO_PAD 4
struct StereoPrepPush {
  PX_ADDR image_l;  // [H*W*C] uint samples
  PX_ADDR image_r;
  PX_ADDR grayp_l;  // [H*stride] full-precision gray, padded
  PX_ADDR grayp_r;
  PX_ADDR gray_l;   // [H*W] 8-bit scale
  PX_ADDR gray_r;
  PX_ADDR feat_l;   // [H*W] uvec2
  PX_ADDR feat_r;
  PX_UINT width;
  PX_UINT height;
  PX_UINT channels;
  PX_UINT shift;    // 0 for 8-bit, 8 for 16-bit input (to the 8-bit scale)
  PX_UINT stride;   // padded gray row, multiple of 4, >= width + 2 * PX_STEREO_PAD
  PX_UINT bt_cap;   // Sobel clip (OpenCV preFilterCap), e.g. 15
};

// One invocation per (run of PX_STEREO_COST_RUN pixels, 16 disparities):
// one uvec4 of 16 uint8 costs per pixel. Dp is a multiple of 16.
struct StereoCostPush {
  PX_ADDR feat_l;  // [H*W] uvec2
  PX_ADDR feat_r;
  PX_ADDR cost;    // [H*W*Dp/4] uint words out
  PX_UINT width;
  PX_UINT height;
  PX_UINT ndisp;
  PX_UINT dpad;
  PX_INT min_disp;
  PX_UINT out_cost;
};

// One dispatch aggregates the two opposite paths +r and -r: a workgroup is a
// line of pixels along r, sweeping forward then backward; lanes hold the
// disparities. No per-path volume: both add into `sum`. The first dispatch
// (spec PX_SPEC_STEREO_FIRST) stores its forward sweep without reading `sum`;
// in sgm_lines the last one (PX_SPEC_STEREO_LAST) runs the winner-takes-all
// on the final sums in registers instead of storing them (disp, conf, disp_r
// and the two WTA fields as in StereoWtaPush).
struct StereoSgmPush {
  PX_ADDR cost;    // [(H*W+1)*Dp/4] uint8 costs
  PX_ADDR gray_l;  // [H*W+1] for the adaptive P2
  PX_ADDR sum;     // [(H*W+1)*Dp/2] uint words (2 x uint16)
  PX_ADDR disp;    // fused WTA outputs, [H*W]
  PX_ADDR conf;
  PX_ADDR disp_r;
  PX_UINT width;
  PX_UINT height;
  PX_UINT ndisp;    // D (disparities min_disp .. min_disp+D-1)
  PX_INT min_disp;
  PX_INT dx;       // path direction, forward sweep
  PX_INT dy;
  PX_UINT lines;    // number of lines (workgroups)
  PX_UINT p1;
  PX_UINT p2;
  PX_UINT out_cost; // cost of a match outside the right image
  PX_UINT adaptive; // 1: P2' = max(P1, P2 / (|dI| + 1))
  PX_UINT uniqueness;
  PX_UINT subpixel;
  PX_UINT pad PX_ZERO;
};

struct StereoWtaPush {
  PX_ADDR sum;     // [H*W*Dp/2] uint16 sums, or [H*W*Dp/4] uint8 costs (VOL8)
  PX_ADDR disp;    // [H*W] float out
  PX_ADDR disp_r;  // [H*W] int out
  PX_ADDR conf;    // [H*W] float out
  PX_UINT width;
  PX_UINT height;
  PX_UINT ndisp;
  PX_UINT dpad;      // Dp
  PX_INT min_disp;
  PX_UINT uniqueness; // percent, 0 = off
  PX_UINT subpixel;   // 1: parabola
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(StereoPrepPush) == 88 && offsetof(StereoPrepPush, width) == 64);
static_assert(sizeof(StereoCostPush) == 48 && offsetof(StereoCostPush, width) == 24);
static_assert(sizeof(StereoSgmPush) == 104 && offsetof(StereoSgmPush, width) == 48 &&
              offsetof(StereoSgmPush, adaptive) == 88);
static_assert(sizeof(StereoWtaPush) == 64 && offsetof(StereoWtaPush, width) == 32 &&
              offsetof(StereoWtaPush, pad) == 60);

// gray, prep: one invocation per (padded) pixel and gl_WorkGroupID.z = image,
// so their group counts are explicit (dispatch_groups). cost: one invocation
// per (run, 16 disparities). sgm: one workgroup (one subgroup, PX_SPEC_STEREO_SG)
// per line; sgm_lines: one lane per line. wta: one invocation per pixel.
inline constexpr KernelDecl<StereoPrepPush> kGray{"stereo/gray", 0, {PX_STEREO_PREP_WG, 1, 1}};
inline constexpr KernelDecl<StereoPrepPush> kPrep{"stereo/prep", 0, {PX_STEREO_PREP_WG, 1, 1}};
inline constexpr KernelDecl<StereoCostPush> kCost{"stereo/cost", 0, {PX_STEREO_COST_WG, 1, 1}};
inline constexpr KernelDecl<StereoSgmPush> kSgm{"stereo/sgm", 0, {0, 1, 1}};
inline constexpr KernelDecl<StereoSgmPush> kSgmLines{"stereo/sgm_lines", 0, {0, 1, 1}};
inline constexpr KernelDecl<StereoWtaPush> kWta{"stereo/wta", 0, {PX_STEREO_WTA_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
