#pragma once
// SIFT on the CPU, stage by stage: the reference the GPU kernels are tested
// against, and the pieces both share (the scale-space plan, blur taps, the
// downscale, the final selection). Plain loops, VLFeat's formulas; octave
// coordinates are VLFeat's (pixel (x, y) has its centre at (x, y)), Gaussian
// levels of an octave are stored as planes -1 .. S+1 (index = level + 1).
#include <array>
#include <cstdint>
#include <vector>

#include "core/image.h"
#include "sfm/sift.h"

namespace px::sfm::sift {

// The scale space both implementations build for an image of w x h.
struct Plan {
  struct Octave {
    int o = 0, w = 0, h = 0;  // octave o is the image scaled by 2^-o
  };
  int levels = 3;  // S
  int first_octave = -1;
  double sigma0 = 0;  // octave-relative sigma of level 0 (level -1 is 1.6)
  std::vector<Octave> octaves;
  // taps[0]: the first octave's level -1 from the nominal 0.5 camera blur;
  // taps[1 + s]: level s-1 to level s, s = 0 .. S+1.
  std::vector<std::vector<float>> taps;
  float extrema_threshold = 0;  // 0.8 * peak threshold (VLFeat's first pass)
};
Plan make_plan(int width, int height, const SiftOptions& opt);

// VLFeat's Gaussian: W = max(ceil(4 sigma), 1) and taps[|j|] for j = -W..W, normalised.
std::vector<float> gaussian_taps(double sigma);

// COLMAP's downscale to max_size on the longer side (int(w * scale)), with a
// triangle filter widened by the scale; `scale` (x, y) maps back to the
// input's pixels. Returns the input unchanged when it fits.
ImageF limit_size(const ImageF& gray, int max_size, std::array<double, 2>& scale);

ImageF upsample2(const ImageF& im);    // VLFeat's: even samples copied, odd ones averaged; rows then columns
ImageF downsample2(const ImageF& im);  // samples (2x, 2y), w / 2 x h / 2
ImageF blur(const ImageF& im, const std::vector<float>& taps);  // rows then columns, edges replicated

// Levels -1 .. S+1 of an octave from its level -1.
std::vector<ImageF> octave_levels(ImageF level_m1, const Plan& plan);
// Level -1 of the first octave from the image.
ImageF first_level(const ImageF& gray, const Plan& plan);

// Strict 3x3x3 DoG extrema beyond +-threshold, DoG levels 0..S-1, in (s, y, x) order.
std::vector<Candidate> find_extrema(const std::vector<ImageF>& gauss, float threshold);
Refined refine(const std::vector<ImageF>& gauss, const Candidate& c, const Plan& plan,
               const SiftOptions& opt);
// Up to max_ori orientations, strongest first (ties: lower bin), radians in [0, 2 pi).
std::vector<float> orientations(const std::vector<ImageF>& gauss, const Refined& k, int max_ori);
// VLFeat's descriptor: normalised, clamped at 0.2, renormalised; VLFeat's bin order.
std::array<float, 128> raw_descriptor(const std::vector<ImageF>& gauss, const Refined& k, float angle);
// RootSIFT or not, COLMAP's bin order and quantisation min(255, round(512 v)).
std::array<uint8_t, 128> finish_descriptor(const std::array<float, 128>& d, SiftOptions::Normalization n);

// One detected feature before selection.
struct Detection {
  uint64_t key = 0;  // (octave, level, y, x) of the extremum, orientation index
  Keypoint kp;
  std::array<uint8_t, 128> desc{};
};
uint64_t detection_key(int octave_index, const Candidate& c, int orientation_index);
// Octave pixels (VLFeat's) to the input image's pixels (COLMAP's), through the downscale.
Keypoint to_image(const Refined& k, float angle, int octave, const std::array<double, 2>& scale);
// Sorted by key; beyond max_num_features the largest scales are kept (ties: key order).
FeatureSet select_features(std::vector<Detection> d, int max_num_features);

// The whole pipeline on the CPU.
FeatureSet extract_cpu(const ImageF& gray, const SiftOptions& opt);

}  // namespace px::sfm::sift
