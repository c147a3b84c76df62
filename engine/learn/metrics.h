#pragma once
// Image quality metrics shared by splatting, NeRF and `parallax eval images`.
// Images are float in [0, 1]; metrics average over all channels.
#include <string>
#include <vector>

#include "core/image.h"

namespace px::learn {

// 10 log10(1 / MSE); +inf for identical images. Sizes must match.
double psnr(const ImageF& a, const ImageF& b);

// SSIM (Wang et al. 2004) with an 11x11 Gaussian window, sigma 1.5,
// C1 = 0.01^2, C2 = 0.03^2, valid region only (no padding), mean over
// channels: the definition the 3DGS and NeRF papers report.
double ssim(const ImageF& a, const ImageF& b);

// RGBA over a constant background -> RGB; RGB passes through; gray -> RGB.
ImageF to_rgb(const ImageF& im, float background);

struct ImageScore {
  std::string name;
  double psnr, ssim;
};

// Pairs files by name in two folders (PNG/JPG/EXR), composites RGBA over
// `background`, and scores each pair. Throws px::Error for a missing pair or
// a size mismatch, naming the file. With `error_dir`, also writes
// <stem>_error.png there for each pair: the per-pixel mean |pred - gt| over
// the channels, colour-mapped over [0, kErrorMapMax]; nothing is written
// unless every pair scores.
// A negative `background` detects it: the mean of the predictions over the
// pixels where the ground truth is transparent (alpha < 0.5), rounded to
// black or white; `used` (when given) receives the value composited over,
// and -1 when no ground-truth pixel was transparent (nothing depends on it).
inline constexpr float kErrorMapMax = 0.25f;
std::vector<ImageScore> eval_image_dirs(const std::string& pred_dir, const std::string& gt_dir,
                                        float background, const std::string& error_dir = {},
                                        float* used = nullptr);

// Per-pixel mean |a - b| over the channels (same sizes).
ImageF abs_error(const ImageF& a, const ImageF& b);

}  // namespace px::learn
