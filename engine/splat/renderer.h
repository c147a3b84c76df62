#pragma once
// The GPU rasterizer: projection, binning (scan + radix sort of 32-bit
// tile | depth keys), per-tile ranges, front-to-back
// blending, and the backward pass to every parameter.
//
// One view per call. A step is two submits: (1) projection + scan of tiles
// touched, whose total sizes the intersection buffers; (2) everything else
// (binning, sort, blend, and for training loss and backward with Adam fused).
#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "core/image.h"
#include "gpu/buffer.h"
#include "gpu/primitives.h"
#include "gpu/radix_sort.h"
#include "gpu/stream.h"
#include "learn/adam.h"
#include "splat/model.h"
#include "splat/splat_interface.h"

namespace px::splat {

// Pinhole camera, world -> camera in OpenCV axes (x right, y down, z forward).
struct Camera {
  std::array<float, 9> R = {1, 0, 0, 0, 1, 0, 0, 0, 1};  // row-major
  std::array<float, 3> t = {0, 0, 0};
  float fx = 100, fy = 100, cx = 50, cy = 50;
  int width = 100, height = 100;
  std::array<float, 3> center() const;  // -R^T t
  // From a camera-to-world matrix in OpenGL axes (NeRF / Blender: y up, z back).
  static Camera from_c2w_opengl(const float c2w[16], float fx, float fy, float cx, float cy, int w, int h);
  // Looking from `eye` at `target` with `up` (world).
  static Camera look_at(const std::array<float, 3>& eye, const std::array<float, 3>& target,
                        const std::array<float, 3>& up, float fx, int w, int h);
};

struct RenderOptions {
  std::array<float, 3> background = {0, 0, 0};
  uint32_t sh_degree = 3;      // active degree (<= model degree)
  bool antialiased = false;    // Mip-Splatting opacity compensation
  bool deterministic = false;  // bit-identical backward (no atomics)
  bool force_cas = false;      // use the compare-and-swap kernel even with float atomics
  // Kernels with a binding variant: 1 or 0 forces bindings or device
  // addresses (bit-identical results); -1 takes gpu::prefer_bindings where
  // the arrays fit one binding.
  int bindings = -1;
};

// What record_backward does besides the gradients of the image loss.
struct BackwardOptions {
  // MCMC regularisers: opacity_reg * mean sigmoid(o) + scale_reg * mean
  // exp(s) join the loss.
  float opacity_reg = 0, scale_reg = 0;
  // With moments (the params layout), every parameter takes its Adam step in
  // place with its group's rate, inside the backward pass; the gradients are
  // then never written (gradients() is stale).
  gpu::Buffer *m = nullptr, *v = nullptr;
  learn::AdamStep adam{};
  float lr_means = 0, lr_scales = 0, lr_quats = 0, lr_opacities = 0, lr_dc = 0, lr_rest = 0;
};

struct RenderImages {
  ImageF color;  // W x H x 4: rgb (background composited), alpha
  ImageF depth;  // W x H x 1: sum of w z
};

// Records the D-SSIM gradient (11x11 Gaussian window, zero padding) of
// weight * (1 - mean SSIM) into grad [P][4] (added); parts [P] receives the
// per-pixel sum of SSIM over rgb. pred/target [P][4]; tmp/mom >= P * 15 floats.
// bindings: 1 or 0 forces the kernel's binding or address variant (the same
// result bit for bit); -1 takes gpu::prefer_bindings where the arrays fit
// one binding.
void record_dssim(gpu::Context& ctx, gpu::Stream& s, const gpu::Buffer& pred, const gpu::Buffer& target,
                  gpu::Buffer& grad, gpu::Buffer& tmp, gpu::Buffer& mom, gpu::Buffer& parts, uint32_t width,
                  uint32_t height, float weight, int bindings = -1);

class Renderer {
 public:
  explicit Renderer(gpu::Context& ctx);

  // Uploads a model; resets gradient and densification buffers.
  void set_model(const Model& m);
  Model download_model() const;
  size_t size() const { return n_; }
  uint32_t sh_degree() const { return degree_; }

  // Submit 1: projection and scan; returns the number of intersections.
  uint64_t prepare(const Camera& cam, const RenderOptions& o);
  // GPU milliseconds per stage of the last prepare().
  const std::vector<std::pair<std::string, double>>& prepare_timings() const { return prepare_ms_; }
  // Records binning, sort, ranges and blending into `s` (after prepare()).
  void record_forward(gpu::Stream& s);
  // Records the backward pass from grad_image() into the param gradients,
  // or into an Adam step of the params (BackwardOptions).
  void record_backward(gpu::Stream& s, const BackwardOptions& o = {});
  // Records the MCMC position noise (SplatMcmcPush), after the step.
  void record_mcmc(gpu::Stream& s, uint32_t seed, float noise);
  // Records the L1 loss against target() into grad_image() (weight w per element).
  void record_l1(gpu::Stream& s, float weight);
  // Adds weight * D-SSIM's gradient to grad_image() (after record_l1); ssim_parts() gets per-pixel SSIM sums.
  void record_dssim(gpu::Stream& s, float weight);
  gpu::Buffer& ssim_parts() { return ssim_parts_; }

  // Convenience: prepare + forward, one view, results downloaded.
  RenderImages render(const Camera& cam, const RenderOptions& o);
  // Convenience: forward + backward for a given dL/d(rgb) image (W x H x 3 or 4).
  void forward_backward(const Camera& cam, const RenderOptions& o, const ImageF& dl_drgb,
                        const BackwardOptions& bo = {});

  // Gradients in the flat params layout (Model::flatten order) of the last
  // record_backward without an Adam step.
  std::vector<float> gradients() const;
  // Projection records [N] and tiles touched [N] of the last prepare().
  std::vector<shaderio::ProjectedSplat> projected() const;
  std::vector<uint32_t> tiles_touched() const;
  // Sorted keys [M] (tile << depth_key_bits() | depth key, PX_SPLAT_DEPTH_SPAN)
  // and the Gaussian of each sorted key.
  std::vector<uint32_t> sorted_keys() const;
  std::vector<uint32_t> sorted_gaussians() const;
  std::vector<uint32_t> tile_ranges() const;
  uint64_t intersections() const { return m_; }
  uint32_t key_bits() const;  // bits sorted: tile bits + depth_key_bits()
  uint32_t depth_key_bits() const;

  gpu::Buffer& params() { return params_; }
  gpu::Buffer& target() { return target_; }
  gpu::Buffer& densify() { return densify_; }
  const gpu::Buffer& densify() const { return densify_; }
  gpu::Buffer& loss_parts() { return loss_parts_; }
  const gpu::Buffer& out_color() const { return out_color_; }
  const gpu::Buffer& out_depth() const { return out_depth_; }  // [P] sum of w z
  uint32_t pixels() const { return uint32_t(cam_.width) * uint32_t(cam_.height); }
  const Camera& camera() const { return cam_; }
  RenderImages download_images() const;
  // Bytes of GPU memory per Gaussian (params, grads, projection, per-view scratch) and in total.
  uint64_t bytes_allocated() const;

 private:
  gpu::TypedKernel<shaderio::SplatPush> raster_kernel(
      const shaderio::KernelDecl<shaderio::SplatPush>& decl) const;
  uint32_t tile_bits() const;
  uint64_t param_floats() const { return n_ * (11 + 3 * uint64_t(K_)); }  // the params / grads layout
  void write_frame();
  gpu::Context& ctx_;
  gpu::Primitives prim_;
  gpu::RadixSort sort_;
  size_t n_ = 0;
  uint32_t degree_ = 0, K_ = 1;
  uint64_t m_ = 0;
  Camera cam_;
  RenderOptions opt_;
  std::vector<std::pair<std::string, double>> prepare_ms_;
  gpu::Buffer frame_, params_, grads_, proj_, counts_, offsets_, densify_, g2d_;
  gpu::Buffer keys_, vals_, gid_, g2d_isect_, ranges_;
  gpu::Buffer out_color_, out_depth_, out_last_, grad_image_, target_, loss_parts_;
  gpu::Buffer ssim_tmp_, ssim_mom_, ssim_parts_;
};

}  // namespace px::splat
