// engine/splat: 3D Gaussian splatting. Shared by GLSL and C++.
//
// Every per-Gaussian and per-intersection array is reached by device address
// (PX_ADDR) so scenes may exceed maxStorageBufferRange (128 MiB on lavapipe).
// The addresses and the camera of one view live in a small SplatFrame buffer
// (host-written, one per view); kernels get its address in a 16-byte push.
//
// Shapes (N Gaussians, K = (sh_degree_max + 1)^2 SH coefficients, M
// tile/Gaussian intersections, P = width * height pixels, T tiles):
//   params   one float buffer, segments back to back:
//            means [N][3] | log_scales [N][3] | quats [N][4] (w x y z) |
//            opacity logits [N] | sh [N][K][3] (coefficient-major, rgb inner)
//   grads    same layout as params
// Kernels are push-constant + addresses; those with a binding variant
// (PX_SPEC_SPLAT_BIND, PX_SPEC_SSIM_BIND) also take bindings, for hosts where
// they are cheaper (gpu/probe.h).
#ifndef PX_SPLAT_INTERFACE_H
#define PX_SPLAT_INTERFACE_H
#include "common/interface.h"
PX_SHADERIO_BEGIN

#define PX_SPLAT_TILE 16                       // tile edge in pixels
#define PX_SPLAT_TILE_PIXELS (PX_SPLAT_TILE * PX_SPLAT_TILE)
#define PX_SPLAT_WG 256                        // per-Gaussian / per-item kernels
// Blending (rasterize_fwd/bwd): a tile's workgroup is exactly one subgroup,
// its size in spec constant PX_SPEC_SPLAT_WG (8 to 256, dividing 256), and
// each lane blends 256 / WG pixels.
#define PX_SPEC_SPLAT_WG 0
#define PX_SPEC_SPLAT_K 1      // project_bwd: SH coefficients stored per Gaussian
#define PX_SPEC_SPLAT_DET 2    // project_bwd, rasterize_bwd: 1 = deterministic mode
#define PX_SPEC_SPLAT_ADAM 3   // project_bwd: 1 = step the parameters (SplatBwdPush)
#define PX_SPEC_SPLAT_KA 4     // project_bwd: SH coefficients of the active degree (<= K)
#define PX_SPEC_SPLAT_BIND 5   // project_fwd/bwd: 1 = their arrays through bindings, else device addresses
#define PX_SPLAT_G2D 9                         // per-Gaussian 2D grads: mean2d xy, conic abc, opacity, rgb
#define PX_SPLAT_MAX_SH 16                     // degree 3

// Flags in SplatFrame.flags.
#define PX_SPLAT_ANTIALIASED 1u   // Mip-Splatting opacity compensation

// Blending constants (the reference rasterizer's).
#define PX_SPLAT_ALPHA_MAX 0.99
#define PX_SPLAT_ALPHA_MIN (1.0 / 255.0)
#define PX_SPLAT_T_MIN 0.0001
#define PX_SPLAT_LOWPASS 0.3
#define PX_SPLAT_NEAR 0.01
// Sort keys are 32-bit: tile << depth bits | depth key. The depth key is the
// distance of z's float bits from the near plane's (it orders like z), whose
// first PX_SPLAT_DEPTH_SPAN bits (32 octaves: z up to 4e7) are kept in
// 32 - tile bits (at most 28; at least PX_SPLAT_DEPTH_MIN_BITS): relative
// resolution 2^-(bits - 5), 2^-17 at 400x400 and 2^-14 at 1080p. Depths in
// one step keep the Gaussians' order (the sort is stable).
#define PX_SPLAT_DEPTH_SPAN 28
#define PX_SPLAT_DEPTH_MIN_BITS 12
// Binning: rectangles of more tiles than this skip the exact tile test (its
// per-tile loop would dominate projection); slack on the test's threshold.
#define PX_SPLAT_EXACT_TILES 256u
#define PX_SPLAT_TAU_MARGIN 1e-3

struct SplatFrame {
  // Model (all float).
  PX_ADDR means;      // [N][3]
  PX_ADDR scales;     // [N][3] log-scales
  PX_ADDR quats;      // [N][4] w x y z, not necessarily normalised
  PX_ADDR opacities;  // [N] logits
  PX_ADDR sh;         // [N][K][3]
  PX_ADDR grads;      // gradients, the params layout (0 until a pass writes them)
  // Projection.
  PX_ADDR proj;       // [N] ProjectedSplat
  PX_ADDR counts;     // [N] uint tiles touched (0 = culled)
  PX_ADDR offsets;    // [N] uint inclusive scan of counts
  // Binning.
  PX_ADDR keys;       // [M] uint: tile << key_depth_bits | depth key (splat_depth_key)
  PX_ADDR vals;       // [M] uint pre-sort intersection index
  PX_ADDR isect_gid;  // [M] uint Gaussian of a pre-sort intersection
  PX_ADDR ranges;     // [T][2] uint [start, end) into the sorted keys
  // Images.
  PX_ADDR out_color;  // [P][4] float rgb (background composited) + alpha
  PX_ADDR out_depth;  // [P] float expected depth (sum w z, not normalised)
  PX_ADDR out_last;   // [P] uint sorted index one past the last contributor
  PX_ADDR grad_image; // [P][4] float dL/d(rgb), alpha ignored
  PX_ADDR g2d;        // [N][9] float 2D grads (atomic mode)
  PX_ADDR g2d_isect;  // [M][9] float per-intersection partials (deterministic mode)
  PX_ADDR densify;    // [N][2] float: sum of |dL/dmean2d| (NDC), views seen
  PX_ADDR target;     // [P][4] float ground-truth rgb(a) for the loss
  PX_ADDR loss_parts; // [ceil(P / PX_SPLAT_WG)][2] float per-workgroup sums of |d| and d^2
  // Camera: world -> camera (OpenCV: x right, y down, z forward).
  PX_FLOAT rot[9];    // row-major R
  PX_FLOAT trans[3];  // t: p_cam = R p + t
  PX_FLOAT campos[3]; // camera centre in world
  PX_FLOAT fx, fy, cx, cy;
  PX_FLOAT lim_x, lim_y;  // 1.3 * tan(half fov): Jacobian clamp
  PX_FLOAT bg[3];
  PX_FLOAT l1_weight;     // loss: gradient weight of L1 (1 / (3 P) scaled)
  PX_UINT n;              // Gaussians
  PX_UINT width, height, tiles_x, tiles_y;
  PX_UINT sh_degree;      // active degree, <= sh_degree_max
  PX_UINT sh_coeffs;      // K stored per Gaussian
  PX_UINT flags;
  PX_UINT n_isect;        // M (after the count pass)
  PX_UINT key_depth_bits; // low bits of a key holding the depth (32 - tile bits, at most 28)
  PX_UINT pad PX_ZERO;
};

// One Gaussian's projection (SplatFrame.proj, [N]): written by project_fwd,
// read by emit_keys and the blending kernels, all through
// splat_load_projected / splat_store_projected (splat_common.glsl); the host
// reads it with Renderer::projected(). 48 bytes: three vec4s' worth of
// floats, all zero for a culled Gaussian.
struct ProjectedSplat {
  PX_FLOAT x, y;                        // mean, pixels
  PX_FLOAT depth;                       // camera z
  PX_FLOAT opacity;                     // activated (with the antialiasing compensation)
  PX_FLOAT conic_a, conic_b, conic_c;   // inverse 2D covariance [a b; b c]
  PX_FLOAT rx;                          // extent in x, pixels (splat_extent)
  PX_FLOAT r, g, b;                     // colour for this view
  PX_FLOAT ry;                          // extent in y
};

struct SplatPush {
  PX_ADDR frame;  // SplatFrame
  PX_UINT n;      // items this dispatch covers
  PX_UINT pad PX_ZERO;
};

// D-SSIM loss (11x11 Gaussian window, sigma 1.5, zero padding, the
// reference's), four passes over images [P][4] (rgb used), the pass in spec
// constant PX_SPEC_SSIM_PASS (a runtime switch would run every pass's code on
// lavapipe, which predicates branches instead of taking them):
//   0 horizontal blur of x, y, x^2, y^2, xy      pred, target -> tmp [P][15]
//   1 vertical blur -> moments (registers),      tmp -> mom [P][9] (stride 15);
//     SSIM map and its partials A, B, C            parts [P] (sum over rgb of S)
//   2 horizontal blur of A, B, C                 mom -> tmp [P][9] (stride 15)
//   3 vertical blur, combine, add to grad        tmp, pred, target -> grad [P][4] (+=)
struct SplatSsimPush {
  PX_ADDR pred;    // [P][4]
  PX_ADDR target;  // [P][4]
  PX_ADDR tmp;     // [P][15]
  PX_ADDR mom;     // [P][15]
  PX_ADDR grad;    // [P][4]
  PX_ADDR parts;   // [P] float
  PX_UINT width, height, pad PX_ZERO;
  PX_FLOAT weight;  // loss = weight * (1 - mean SSIM over P pixels and 3 channels)
};
#define PX_SPEC_SSIM_PASS 0
#define PX_SPEC_SSIM_BIND 1   // 1: the arrays through bindings 0-5, else device addresses
#define PX_SPLAT_SSIM_RUN 8   // pixels per thread along the blur axis

// project_bwd. The MCMC regularisers (3DGS-MCMC: opacity_reg * mean
// sigmoid(o) + scale_reg * mean exp(s) in the loss) add their gradients
// here. With PX_SPEC_SPLAT_ADAM the gradients never reach memory: each
// thread takes its Gaussian's Adam step in place (learn/adam.glsl; moments
// m, v in the params layout, one rate per group), which saves writing,
// reading and clearing every gradient. Coefficients past the active degree
// have zero gradients and, as the degree only rises, zero moments: their
// step is the identity, so it is skipped.
struct SplatBwdPush {
  PX_ADDR frame;  // SplatFrame
  PX_UINT n;      // Gaussians
  PX_FLOAT opacity_reg;  // already divided by N
  PX_ADDR m;      // [params] first moment (ADAM)
  PX_ADDR v;      // [params] second moment (ADAM)
  PX_FLOAT beta1, beta2, eps, bias1, bias2;  // bias = 1 - beta^t
  PX_FLOAT lr_means, lr_scales, lr_quats, lr_opacities, lr_dc, lr_rest;
  PX_FLOAT scale_reg;    // already divided by 3N
};

// MCMC position noise (3DGS-MCMC), one thread per Gaussian after the Adam
// step: moves each mean by noise * Sigma z, z ~ N(0, I) from a counter hash
// of (seed, Gaussian), where noise = lr_pos * noise_lr * sigmoid(100 (1 - op
// - 0.995)): the nearly transparent Gaussians explore, the others stay put.
struct SplatMcmcPush {
  PX_ADDR frame;  // SplatFrame (params)
  PX_UINT n, seed;
  PX_FLOAT noise;  // lr_pos * noise_lr
  PX_UINT pad PX_ZERO;
};

#ifdef __cplusplus
static_assert(sizeof(SplatMcmcPush) == 24);
static_assert(sizeof(SplatBwdPush) == 80);
static_assert(sizeof(SplatSsimPush) == 64);
static_assert(offsetof(SplatFrame, rot) == 22 * 8);
static_assert(offsetof(SplatFrame, n) == 22 * 8 + 25 * 4);
static_assert(sizeof(SplatFrame) == 22 * 8 + 36 * 4);
static_assert(sizeof(SplatPush) == 16);
static_assert(sizeof(ProjectedSplat) == 48 && offsetof(ProjectedSplat, conic_a) == 16 &&
              offsetof(ProjectedSplat, r) == 32 && offsetof(ProjectedSplat, ry) == 44);
static_assert(PX_SPLAT_TILE_PIXELS == PX_SPLAT_WG);

// Per-item kernels (PX_SPLAT_WG): project_fwd/bwd, emit_keys, mcmc per
// Gaussian; tile_ranges per intersection; loss_l1 per pixel; loss_ssim per
// run of PX_SPLAT_SSIM_RUN pixels. Blending: one workgroup (one subgroup,
// PX_SPEC_SPLAT_WG) per tile.
inline constexpr KernelDecl<SplatPush> kProjectFwd{"splat/project_fwd", 3, {PX_SPLAT_WG, 1, 1}};
inline constexpr KernelDecl<SplatPush> kEmitKeys{"splat/emit_keys", 0, {PX_SPLAT_WG, 1, 1}};
inline constexpr KernelDecl<SplatPush> kTileRanges{"splat/tile_ranges", 0, {PX_SPLAT_WG, 1, 1}};
inline constexpr KernelDecl<SplatPush> kRasterizeFwd{"splat/rasterize_fwd", 0, {0, 1, 1}};
inline constexpr KernelDecl<SplatPush> kRasterizeBwd{"splat/rasterize_bwd", 0, {0, 1, 1}};
inline constexpr KernelDecl<SplatPush> kRasterizeBwdCas{"splat/rasterize_bwd_cas", 0, {0, 1, 1}};
inline constexpr KernelDecl<SplatPush> kLossL1{"splat/loss_l1", 0, {PX_SPLAT_WG, 1, 1}};
inline constexpr KernelDecl<SplatSsimPush> kLossSsim{"splat/loss_ssim", 6, {PX_SPLAT_WG, 1, 1}};
inline constexpr KernelDecl<SplatBwdPush> kProjectBwd{"splat/project_bwd", 8, {PX_SPLAT_WG, 1, 1}};
inline constexpr KernelDecl<SplatMcmcPush> kMcmc{"splat/mcmc", 0, {PX_SPLAT_WG, 1, 1}};
#endif
PX_SHADERIO_END
#endif
