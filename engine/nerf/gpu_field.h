#pragma once
// The NeRF on the GPU: parameters, Adam state and occupancy grid in device
// buffers; one training step is two submits:
//   march (count) -> scan -> march (write, empty space skipped) | field_fwd
//   over the marched samples -> composite (count used) -> scan -> compact
//   -> field_fwd (+acts) -> composite (loss, dL/draw) -> field_bwd (deltas, grid atomics)
//   -> wgrad (split-K, fixed order) -> adam [-> occupancy update, see occupancy_update_due]
#include <array>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/image.h"
#include "gpu/buffer.h"
#include "gpu/context.h"
#include "gpu/primitives.h"
#include "gpu/stream.h"
#include "nerf/dataset.h"
#include "nerf/nerf.h"

namespace px::nerf {

enum class GradMode { cas = 0, atomic = 1, fixed = 2 };

// The photometric loss (CompositePush::loss takes its value).
enum class Loss : uint32_t { l2 = 0, huber = 1 };

struct TrainOptions {
  uint32_t target_samples = 1u << 18;  // per batch (compacted samples); capacity 1.25x must fit 2^19 rows
  uint32_t initial_rays = 4096;
  uint32_t max_rays = 1u << 18;
  float lr = 1e-2f, beta1 = 0.9f, beta2 = 0.99f, eps = 1e-15f, l2 = 1e-6f;
  uint32_t decay_start = 20000, decay_interval = 10000;
  float decay_base = 0.33f;
  // Rendering, meshing and the saved model use an EMA of the weights
  // (instant-ngp's Ema optimizer, decay 0.95); 0 = the trained weights.
  float ema_decay = 0.95f;
  Loss loss = Loss::l2;
  bool random_bg = true;  // for RGBA data
  std::array<float, 3> bg = {1, 1, 1};
  bool deterministic = false;
  // Occupancy: updated after every step at first, the gap growing by one
  // every 16 steps up to occ_interval (instant-ngp's clamp(step / 16, 1, 16)),
  // so the untrained field's density decays out of empty space within tens
  // of steps. Each update takes one random point in every cell (instant-ngp
  // does so in its first 256 steps, then samples a quarter of the cells
  // uniformly and a quarter among occupied ones); bits used after the first.
  uint32_t occ_interval = 16;
  float occ_decay = 0.95f, occ_threshold = 0.01f;
  uint32_t max_steps_per_ray = 1024;
  // Two-phase density inference before compaction: the first infer_prefix
  // samples of every ray, then the rest of the rays still open. Exact for
  // any prefix; it skips most samples behind opaque surfaces. -1 picks the
  // prefix each step from the last step's rays (next_prefix), 0 = one pass.
  int infer_prefix = -1;
  // Training reads the hash grid from an fp16 copy (instant-ngp keeps its
  // grid in fp16): half the bytes per gather; Adam keeps the fp32 master
  // weights and refreshes the copy. Render, mesh and the model stay fp32.
  bool half_grid = false;
  void check() const;
};

// Whether the occupancy grid updates after (1-based) training step `step`:
// every step at first, every max_interval steps from step 16 * max_interval.
bool occupancy_update_due(uint32_t step, uint32_t max_interval);
// The two-phase inference's prefix for rays like these (marched and used
// samples per ray): the candidate evaluating fewest samples, sum min(m, K)
// + sum over used > K of (m - K); 0 (one pass) unless that saves a tenth.
uint32_t next_prefix(const std::vector<uint32_t>& marched, const std::vector<uint32_t>& used);
// Updates after steps below this sample every cell; later ones instant-ngp's
// sparse set: a quarter of the cells drawn uniformly, a quarter among the
// occupied ones. Cells left out only decay.
inline constexpr uint32_t kOccDenseSteps = 256;

struct StepStats {
  float loss = 0;
  uint32_t rays = 0;
  uint32_t marched = 0;  // samples marched (before compaction)
  uint32_t samples = 0;  // samples trained: the ones compositing used, <= capacity
  double ms = 0;
};

class GpuField {
 public:
  GpuField(gpu::Context& ctx, const Model& model);
  ~GpuField();

  const Model& model() const { return model_; }
  // Copies the inference weights (the EMA while training with ema_decay > 0)
  // and the occupancy grid back into model() and returns it.
  const Model& sync();

  // Training.
  void set_data(const Dataset& data, const TrainOptions& opt);
  StepStats step();
  uint32_t steps() const { return model_.step; }
  // Checkpoints: Adam's moments, the trained weights and the ray count beside a model
  // saved from sync() (docs/formats.md, "NeRF optimizer state"). Load after
  // set_data(), into a field built from that model; the run then continues
  // as if it had not stopped (bit-identical in deterministic mode).
  void save_state(const std::filesystem::path& path);
  void load_state(const std::filesystem::path& path);
  GradMode grad_mode() const { return mode_; }
  // GPU milliseconds per stage of the last step.
  const std::vector<std::pair<std::string, double>>& timings() const { return timings_; }

  // Rendering: rgb over bg (3 channels), optional expected depth (grid units / scale)
  // and opacity 1 - T (1 channel; with bg = 0 the rgb is premultiplied by it).
  ImageF render(const NerfCamera& cam, const std::array<float, 3>& bg, ImageF* depth = nullptr,
                ImageF* opacity = nullptr);
  // Density sigma at grid-space points.
  std::vector<float> density(const std::vector<Vec3>& pts);

  // Kernel-level entry points for the tests. Samples are (pos, dt, dir, t).
  std::vector<float> forward(const std::vector<std::array<float, 8>>& samples);
  // Full-layout gradient of sum_s <d_raw[s], raw[s]>; fixed-point mode if `mode` says so.
  std::vector<float> backward(const std::vector<std::array<float, 8>>& samples,
                              const std::vector<std::array<float, 4>>& d_raw, GradMode mode);
  // Runs the occupancy passes once with CPU-provided densities at the cell
  // samples: `density_at` maps grid-space points to sigma; `all` = false
  // takes the sparse set of the updates from kOccDenseSteps on.
  void occupancy_update_with(const std::function<float(const Vec3&)>& density_at, uint32_t seed,
                             bool all = true);
  void upload_model();
  // The weights being trained (sync() gives the inference weights: their EMA).
  std::vector<float> trained_params() const;
  // Activation rows k (0 enc, 1 hd, 2 cin, 3 hc1, 4 hc2, 5.. deltas) of the last forward.
  std::vector<float> activations(int k, uint32_t n) const;
  // Training-mode compositing of given rays: per ray its samples (dt, t) and raw
  // values, against gt colours, background bg, L2 loss with grad_scale 1.
  // Returns dL/draw per sample (4 floats each) and fills per-ray loss.
  std::vector<float> composite_train(const std::vector<std::vector<RaySample>>& rays,
                                     const std::vector<Vec3>& gt, const Vec3& bg, std::vector<float>& loss);

 private:
  struct Bufs;
  void ensure_capacity(uint32_t cap, uint32_t rays);
  uint64_t weights_address(const gpu::Buffer& params) const;  // the MLP part of params
  const gpu::Buffer& inference() const;                       // weights for render/density/sync
  void refresh_half();  // the fp16 grid copy from the trained weights (TrainOptions::half_grid)
  // What a field pass computes and reads.
  struct FieldPass {
    bool save = false;          // store the activations for backward
    bool density_only = false;  // sigma only (occupancy, density queries, the inference pass)
    bool half = false;          // read the grid's fp16 copy (training passes with half_grid)
  };
  void record_field(gpu::Stream& s, const gpu::Buffer& params, gpu::Bind samples, gpu::Bind out,
                    uint64_t count, uint32_t n, FieldPass pass);
  void record_backward(gpu::Stream& s, uint32_t cap, GradMode mode, bool stages);
  void record_adam(gpu::Stream& s, uint32_t step);
  void record_occupancy(gpu::Stream& s, uint32_t seed, bool use_field, bool all);
  void ensure_occ_scratch(uint32_t cells);
  shaderio::OccPush occ_push(uint32_t seed, bool all) const;
  // Two-phase evaluation (SplitPush): buffers for one segment per ray, the
  // copy of a segment of every marched ray (phase 0 the prefix, 1 the open
  // rest), and both phases over the segment buffers: field(s, count), then
  // composite(s, carry_out, carry_in). Two submits of their own; the last
  // field pass and composite are recorded into s.
  void ensure_split(uint32_t cap, uint32_t rays);
  void record_split(gpu::Stream& s, uint32_t phase, uint32_t n_rays, uint32_t prefix,
                    const gpu::Buffer& src_rays, const gpu::Buffer& src_samples);
  void record_two_phase(gpu::Stream& s, uint32_t n_rays, uint32_t prefix, const gpu::Buffer& rays,
                        const gpu::Buffer& samples, const std::function<void(gpu::Stream&, uint32_t)>& field,
                        const std::function<void(gpu::Stream&, bool, bool)>& composite);
  // COUNT: each ray's used samples into b.used, from the marched samples'
  // densities (segments: through the carry).
  void record_count(gpu::Stream& s, const gpu::Buffer& rays, const gpu::Buffer& samples,
                    const gpu::Buffer& raw, uint32_t n_rays, uint32_t seed, bool carry_out, bool carry_in);
  struct MarchOut {
    const gpu::Buffer &rays, &samples, &counts, &total;
  };
  void record_march(gpu::Stream& s, bool train, uint32_t n_rays, uint32_t seed, uint32_t first_pixel,
                    uint32_t n_cams, const gpu::Buffer& cams, uint32_t cap, bool use_occ,
                    const MarchOut& out);

  gpu::Context& ctx_;
  gpu::Primitives prim_;
  Model model_;
  TrainOptions opt_;
  GradMode mode_ = GradMode::cas;
  std::unique_ptr<Bufs> b_;
  std::vector<std::pair<std::string, double>> timings_;
  uint32_t n_rays_ = 0, n_cameras_ = 0;
  uint32_t prefix_ = 32;  // the two-phase inference's prefix this step
  bool has_alpha_ = false, occ_valid_ = false, ema_on_ = false, half_on_ = false;
};

}  // namespace px::nerf
